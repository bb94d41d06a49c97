<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>irb1200_bringup</name>
  <version>0.1.0</version>
  <description>Starts the IRB 1200 work cell: the node registry, the mission (separate processes or one), goals from the command line (the irb1200 CLI).</description>
  <maintainer email="maintainers@irb1200-cell.org">IRB 1200 cell maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>irb1200_plumbing</exec_depend>
  <exec_depend>irb1200_description</exec_depend>
  <exec_depend>irb1200_control</exec_depend>
  <exec_depend>irb1200_tasks</exec_depend>
  <exec_depend>irb1200_bag</exec_depend>
  <exec_depend>irb1200_report</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- ros2 launch irb1200_bringup cell.launch.yaml | mission.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>launch_yaml</exec_depend>
  <!-- irb1200 sweep also needs dask and distributed (pip: requirements.txt; no rosdep key) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
