# Parameters of the simulator node (ros2 run wheelarm_sim simulator
#   --ros-args --params-file config/simulator.yaml). All are read-only at run time.
# The plant is held in its initial pose (resting on four wheels) until the first
# SMC/LQR command; plant time (push_start_s, duration_s) counts from that command.
# "/**" applies the file to the node under any namespace and name (-r __ns:=/r1,
# -r __node:=sim1); a key "simulator:" would apply only to the node /simulator.
/**:
  ros__parameters:
    robot_params_file: ""        # robot YAML; empty = config/robot.yaml of wheelarm_control
    # clock: realtime = paced to the wall clock (the default); lockstep = advance one
    # controller period per command, as fast as the machine allows. Both publish the
    # plant's time on /clock (one simulator per ROS domain, or remap /clock): a controller
    # with use_sim_time:=true then waits when the simulator is starved instead of
    # faulting on stale sensors; one on wall time (its default) faults, as on a robot.
    clock_mode: realtime
    publish_clock: true          # realtime: /clock from the wall time at start (lockstep: always)
    controller_rate_hz: 100.0    # lockstep: one 1/controller_rate_hz per command [Hz]
    physics_rate_hz: 1000.0      # RK4 rate [Hz]; every rate below must divide it
    physics: model               # the plant: model (RK4 of Eq. (1)-(6)) | mujoco (floor, contacts) | mujoco_ideal; docs/MUJOCO.md
    start_mode: auto             # auto (four_wheels with mujoco) | held | four_wheels (rest on four wheels, arm lift first)
    arm_lift_s: 2.0              # four_wheels: the arm lift's ramp to initial_q3_deg [s]
    arm_lift_hold_s: 0.5         # four_wheels: arms held there before the sensors start [s]
    mujoco_integrator: implicitfast  # implicitfast | RK4
    floor_friction: 1.0          # mujoco: wheels on the floor [-]
    skid_friction: 0.1           # mujoco: the body's skid on the floor [-]
    command_timeout_s: 1.0       # lockstep: wall time to wait for a command before reporting [s]
    command_timeout_action: zero # after a timeout: zero (advance with zero current) | wait (resend, keep waiting)
    duration_s: 0.0              # stop after this plant time [s] and print a JSON summary; 0 = run until killed
    # initial state: four-wheeled mode with the arms lifted, qdot = 0
    initial_q1_deg: 90.0
    initial_q3_deg: -120.0
    # sensors (rates and frames)
    imu_rate_hz: 100.0
    gyro_rate_hz: 100.0
    joint_states_rate_hz: 100.0
    true_state_rate_hz: 100.0    # sim/true_state (q1, q2, q3 positions and velocities)
    frame_id: base_link
    imu_mount_rpy_deg: [0.0, 0.0, 0.0]  # the IMU frame in base_link [deg]; imu/data reported in it
    joint_states_style: minimal  # or broadcaster: every joint (casters too) with velocities, as ros2_control's joint_state_broadcaster
    wheel_joints: ["wheel_left", "wheel_right"]   # wheel angle relative to the body, q2 - q1
    arm_joints: ["arm_left", "arm_right"]         # q3
    # command input: motor_command (wheelarm_msgs/MotorCommand, currents [A]) or effort
    # (std_msgs/Float64MultiArray on effort_controller/commands, joint efforts [N m] in
    # command_joints order, as a ros2_control JointGroupEffortController takes them)
    command_interface: motor_command
    command_joints: ["wheel_left", "wheel_right", "arm_left", "arm_right"]
    # sensor models: all off by default
    seed: 0                      # seed of the sensor models' generator
    imu_noise_std_rad: 0.0       # white noise on the IMU pitch [rad]
    gyro_noise_std_rad_s: 0.0    # white noise on the gyro rate [rad/s]
    gyro_bias_rad_s: 0.0         # constant gyro bias [rad/s]
    encoder_counts_per_rev: 0    # encoder quantisation [counts/rev]; 0 = off
    imu_latency_s: 0.0           # sample-to-delivery delays [s]
    gyro_latency_s: 0.0
    joint_latency_s: 0.0
    drop_probability: 0.0        # probability of losing each sensor message, [0, 1)
    # disturbances (robustness studies)
    push_torque_nm: 0.0          # external pitch torque on the body [N m] ...
    push_start_s: 0.0            # ... from this plant time [s] ...
    push_duration_s: 0.0         # ... for this long [s]; 0 = no push
    plant_i_max_arm_a: 0.0       # plant drive current limits [A]; 0 = none
    plant_i_max_wheel_a: 0.0
    plant_scale:                 # plant/controller model mismatch: plant parameter = factor x robot.yaml
      m1: 1.0
      m2: 1.0
      m3: 1.0
      m4: 1.0
      J1: 1.0
      J2: 1.0
      J3: 1.0
      J4: 1.0
      r: 1.0
      l1: 1.0
      l2: 1.0
      L: 1.0
      n1: 1.0
      n2: 1.0
      Kt1: 1.0
      Kt2: 1.0
      g: 1.0
