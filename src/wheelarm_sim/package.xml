<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>wheelarm_sim</name>
  <version>0.1.0</version>
  <description>Simulator of the wheel-arm robot in place of the hardware: the paper's nonlinear model integrated by RK4, sensor models, real-time or lockstep /clock.</description>
  <maintainer email="dev@example.com">wheelarm developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- robot_markers (wheelarm_sim.marker_pub) -->
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>wheelarm_msgs</exec_depend>
  <exec_depend>wheelarm_control</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- the batched plant step, compiled (wheelarm_sim.plant_kernel); imported on its first use -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the MuJoCo plant (wheelarm_sim.mujoco_plant, physics: mujoco); imported only there -->
  <exec_depend>python3-mujoco-pip</exec_depend>
  <!-- trajectory optimisation under the current limits (wheelarm_sim.trajopt); imported only there -->
  <exec_depend>casadi-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
