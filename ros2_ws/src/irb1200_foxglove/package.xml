<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>irb1200_foxglove</name>
  <version>0.1.0</version>
  <description>The IRB 1200 cell live in Foxglove without foxglove_bridge: the foxglove_server node serves the graph's topics over the Foxglove WebSocket protocol and takes goals and parameter changes back.</description>
  <maintainer email="maintainers@irb1200-cell.org">IRB 1200 cell maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>irb1200_plumbing</exec_depend>
  <exec_depend>irb1200_bag</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- also foxglove-sdk (no rosdep key: pip, requirements.txt) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
