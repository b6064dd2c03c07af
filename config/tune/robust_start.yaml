# The start of the tuning run that made config/controller_robust.yaml (docs/ROBUST_DESIGN.md,
# "Tuning"): the hand-found robust design, a full parameter file of the controller node.
# The paper's surfaces, gains and LQR (config/controller.yaml) with, beyond the paper:
# the robust level-1 law (an extended state observer of the sliding dynamics and
# saturation-aware reaching) and dq2 from the wheel encoder and the gyro.
# Hand-found values (seed 0); `wheelarm tune --controller config/tune/robust_start.yaml ...`
# refines them.
# Every number has a range (ros2 param describe /controller <name>); a value outside it
# is refused with the reason. An integer is taken for a number (k2: 3 is 3.0).
# "/**" applies the file to the node under any namespace and name (-r __ns:=/r1,
# -r __node:=ctl1); a key "controller:" would apply only to the node /controller.
/**:
  ros__parameters:
    robot_params_file: ""        # robot YAML; empty = config/robot.yaml installed with the package
    rate_hz: 100.0               # control rate [Hz] (read-only at run time)
    autostart: true              # configure and activate on start-up
    # sliding surface, Eq. (7)
    lambda1: 4.0                 # [1/s]
    lambda2: 2.0                 # [-], Proposition 1 needs >= 2
    lambda3: 1.0                 # [1/s]
    # reaching law, Eq. (11) with tanh(c s) for sgn(s)
    k1: 3.0                      # [rad/s^2] (the paper: 2; a faster reaching of s1 shortens the wheel travel)
    k2: 3.0                      # [rad/s^2] (the paper: 2)
    c: 1.0                       # tanh slope [s/rad]; 0 means sgn
    # Lyapunov matrix of Theorem 1: P = R diag(p_diag) R^T, R = rot(p_rotation_rad)
    p_diag: [40.0, 1.0]
    p_rotation_rad: 0.031415926535897934
    # SMC -> LQR switch, Section V
    switch_enabled: true
    switch_theta_g_deg: 10.0     # |theta_g| below [deg]
    switch_q3_deg: 10.0          # |q3| below [deg]
    switch_dq2_deg_s: 10.0       # |dq2| below [deg/s]
    q_lq: [5.0, 8.0, 3.0, 5.0, 1.0, 1.0]   # Qlq diagonal, Eq. (28)
    r_lq: [20.0, 10.0]                     # Rlq diagonal, Eq. (28)
    # motor current limits [A] (each motor); commands are clipped and flagged; at most the
    # drives' rated 20 A (an assumption: the reference robot names no drive)
    i_max_arm_a: 4.0             # nominal run (-120 deg, c=1, 100 Hz) peaks at 2.58 A (t=0): not hit
    i_max_wheel_a: 12.0          # nominal run peaks at 8.57 A (t=0): not hit; q3(0) = -100 deg needs 14 A
    # estimator and safety
    velocity_filter_tau_s: 0.0   # first-order filter on the encoder difference quotients [s]; 0 = off
    sensor_timeout_periods: 8.0  # no sample for this many control periods (and as long in time) faults
    q1_limit_deg: 100.0          # |q1| beyond this faults the controller
    # input plausibility: a sample beyond a bound is a sensor fault (FAULT, zero current)
    gyro_rate_limit_deg_s: 2000.0     # |dq1| from the rate gyro (a MEMS gyro's range)
    gyro_accel_limit_deg_s2: 100000.0 # |change of dq1| per time between two gyro samples
    arm_angle_limit_deg: 200.0        # |arm encoder|; the arm works in [-180, 0] deg
    wheel_angle_limit_turns: 100000.0 # |wheel encoder|, far from float overflow
    joint_rate_limit_deg_s: 7200.0    # estimated |dq2|, |dq3| (20 turns/s)
    stamp_future_tol_s: 0.1           # a stamp further ahead of its receive time is refused
    # beyond the paper (docs/ROBUST_DESIGN.md)
    dq2_source: "gyro"           # angle: d/dt (wheel encoder + IMU q1); gyro: d/dt wheel encoder + gyro dq1
    q1_filter_tau_s: 0.1         # q1 from a complementary filter of IMU and gyro [s]; 0 = the IMU's q1
    level1_law: "robust"         # smc: the paper's law (11); robust: (11) + observer + saturation-aware reaching
    eso_bandwidth_rad_s: 25.0    # robust law: observer bandwidth [rad/s]; 0 = off
    eso_d_max_rad_s2: 40.0       # robust law: bound of the estimated disturbance [rad/s^2]
    reaching_i_frac: 0.95        # robust law: reaching term kept within this share of the limits; 0 = off
    lqr_q3_integral_weight: 0.0
    lqr_velocity_filter_tau_s: 0.0
    sta_k1: [3.8, 3.5]           # super-twisting law: gains of |s|^(1/2) sgn(s) [(rad/s^3)^(1/2)]
    sta_k2: [7.2, 6.1]           # super-twisting law: gains of the integral of sgn(s) [rad/s^3]
    sta_v_max_rad_s2: 40.0       # super-twisting law: bound of its integral v [rad/s^2]
    arm_first_q3_min_deg: -180.0  # arm first: a start below swings the arm up to it first [deg]; -180/180 = off
    arm_first_q3_max_deg: 180.0   # arm first: a start above swings the arm down to it first [deg]
    arm_first_i_max_a: 1.5        # arm first: bound of the arm current while it swings [A]
    wheel_joints: ["wheel_left", "wheel_right"]
    arm_joints: ["arm_left", "arm_right"]
