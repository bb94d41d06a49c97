<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.4</version>
  <description>
    tf2's TFMessage for a pip-only ROS 2 Jazzy install, whose wheels lack tf2_msgs: the
    upstream definition, so the type and its RIHS01 hash are upstream Jazzy's. Where a full
    ROS 2 install provides tf2_msgs, this copy is not built.
  </description>
  <maintainer email="maintainers@irb1200-cell.org">IRB 1200 cell maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
