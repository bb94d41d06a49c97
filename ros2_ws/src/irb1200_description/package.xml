<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>irb1200_description</name>
  <version>0.1.0</version>
  <description>ABB IRB 1200-5/0.9 and work-cell model: parameters, URDF, kinematics, dynamics (Pinocchio), collision scene (coal).</description>
  <maintainer email="maintainers@irb1200-cell.org">IRB 1200 cell maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>coal</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- also toppra (no rosdep key: pip, requirements.txt) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
