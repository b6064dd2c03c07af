<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>wheelarm_bag</name>
  <version>0.1.0</version>
  <description>Runs of the wheelarm stack recorded to rosbag2 (MCAP, split every second for crash safety) with rosbags, replayed, re-run offline through the controller core, recovered after a hard kill, and decoded to arrays (the report and the end-to-end demo are in wheelarm_tools).</description>
  <maintainer email="dev@example.com">wheelarm developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>wheelarm_msgs</exec_depend>
  <exec_depend>wheelarm_control</exec_depend>
  <exec_depend>wheelarm_sim</exec_depend>
  <!-- rosdep keys as rosdistro defines them (test/test_rosdep.py lists where): rosbags is
       packaged for pip only; the mcap reader (recover.py) has no key of its own, and
       mcap-ros2-support (pip) requires it, so that key brings both -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
