<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>wheelarm_tools</name>
  <version>0.1.0</version>
  <description>The package on top of the wheelarm stack: the wheelarm command (analysis, simulation, sweep, studies), the studies themselves (Monte Carlo robustness, region of attraction, Fig. 7 comparison), the figures, the report of a recorded run, and the main job (demo) that brings up simulator, recorder and controller.</description>
  <maintainer email="dev@example.com">wheelarm developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>wheelarm_control</exec_depend>
  <exec_depend>wheelarm_sim</exec_depend>
  <exec_depend>wheelarm_bag</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>ffmpeg</exec_depend>
  <!-- live: the Foxglove WebSocket server (foxglove-sdk, pip); rosdistro has no key for it:
       rosdep/wheelarm.yaml defines it (docs/FOXGLOVE.md) -->
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
