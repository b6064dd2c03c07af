# ros2_control controllers for running wheelarm's controller on a real robot
# (ROS 2 Jazzy). Give it to the controller manager beside the robot's URDF /
# hardware interface, e.g.
#   ros2 run controller_manager ros2_control_node --ros-args \
#     --params-file config/ros2_control_controllers.yaml -r ~/robot_description:=/robot_description
#   ros2 run controller_manager spawner joint_state_broadcaster imu_sensor_broadcaster effort_controller
#
# The hardware interface must export, for each of the four joints, a `position`
# state interface (`velocity` optional) and an `effort` command interface, and an
# IMU sensor named `imu` with the orientation.* and angular_velocity.* state
# interfaces. Joint names are wheelarm's defaults; if yours differ, set the same
# names in the controller's wheel_joints, arm_joints and command_joints.
#
# The topics these give, and how wheelarm's nodes connect to them (docs/ROS2_CONTROL.md):
#   /joint_states                   sensor_msgs/JointState      -> controller joint_states (no remap needed)
#   /imu_sensor_broadcaster/imu     sensor_msgs/Imu             -> controller imu/data and gyro/data (remap)
#   /effort_controller/commands     std_msgs/Float64MultiArray  <- controller with command_interface:=effort
#                                                                  (relative effort_controller/commands: no
#                                                                  remap needed in the same namespace)
#                                                               <- effort_watchdog: zeros when commands stop
# The controller publishes efforts [N m] in command_joints order, which must be
# the `joints` order of effort_controller below (the defaults agree):
#   ros2 run wheelarm_control controller --ros-args --params-file config/controller.yaml \
#     -p command_interface:=effort \
#     -r imu/data:=/imu_sensor_broadcaster/imu -r gyro/data:=/imu_sensor_broadcaster/imu \
#     -r joint_states:=/joint_states -r effort_controller/commands:=/effort_controller/commands
#   ros2 run wheelarm_control effort_watchdog --ros-args -p timeout_s:=0.1 \
#     -r effort_controller/commands:=/effort_controller/commands

controller_manager:
  ros__parameters:
    update_rate: 500  # [Hz]; wheelarm's controller runs at 100 Hz (rate_hz)

    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster

    imu_sensor_broadcaster:
      type: imu_sensor_broadcaster/IMUSensorBroadcaster

    effort_controller:
      type: effort_controllers/JointGroupEffortController

joint_state_broadcaster:
  ros__parameters:
    # only the four joints the controller reads (without these two lists the
    # broadcaster publishes every joint of the robot, casters included)
    joints:
      - wheel_left
      - wheel_right
      - arm_left
      - arm_right
    interfaces:
      - position
      - velocity

imu_sensor_broadcaster:
  ros__parameters:
    sensor_name: imu
    # orientation = base_link's attitude in a gravity-aligned frame, angular_velocity.y
    # = the pitch rate about base_link's +y (REP-103; wheelarm's conventions)
    frame_id: base_link

effort_controller:
  ros__parameters:
    # = the controller's command_joints (the order of the four efforts)
    joints:
      - wheel_left
      - wheel_right
      - arm_left
      - arm_right
