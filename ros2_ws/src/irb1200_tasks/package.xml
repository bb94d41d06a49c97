<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>irb1200_tasks</name>
  <version>0.1.0</version>
  <description>IRB 1200 task sequencer, goals and task planning (collision-checked trajectories).</description>
  <maintainer email="maintainers@irb1200-cell.org">IRB 1200 cell maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>irb1200_plumbing</exec_depend>
  <exec_depend>irb1200_description</exec_depend>
  <exec_depend>irb1200_control</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
