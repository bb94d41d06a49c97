<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>irb1200_plumbing</name>
  <version>0.1.0</version>
  <description>The IRB 1200 cell's ROS plumbing, with no robot model: topic names and QoS, the node runner and parameter declarations, raw CDR reading and writing of the lockstep streams, the intra-process bus and the watchdog.</description>
  <maintainer email="maintainers@irb1200-cell.org">IRB 1200 cell maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosidl_generator_py</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
