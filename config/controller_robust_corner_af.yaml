# controller_robust_corner.yaml with its arm swung first as in controller_robust_af.yaml
# (wheelarm_control/arm_first.py, docs/results/ARM_FIRST.md): from a start outside
# q3 = -130...-110 deg the arm first goes to the nearest bound with the body on the floor,
# then the robust law lifts. Inside the window it commands as controller_robust_corner.yaml.
# Candidate, not the shipped design.
/**:
  ros__parameters:
    robot_params_file: ''
    rate_hz: 100.0
    autostart: true
    lambda1: 5.5
    lambda2: 2.5
    lambda3: 1.0
    k1: 3.17
    k2: 4.157
    c: 1.0
    p_diag: [20.0, 1.0]
    p_rotation_rad: 0.06283185307179587
    switch_enabled: true
    switch_theta_g_deg: 18.79
    switch_q3_deg: 2.552
    switch_dq2_deg_s: 7.611
    q_lq: [2.399, 0.8, 8.998, 66.58, 0.526, 1.397]
    r_lq: [1992.0, 2.083]
    i_max_arm_a: 4.0
    i_max_wheel_a: 12.0
    velocity_filter_tau_s: 0.0
    sensor_timeout_periods: 8.0
    q1_limit_deg: 100.0
    gyro_rate_limit_deg_s: 2000.0
    gyro_accel_limit_deg_s2: 100000.0
    arm_angle_limit_deg: 200.0
    wheel_angle_limit_turns: 100000.0
    joint_rate_limit_deg_s: 7200.0
    stamp_future_tol_s: 0.1
    dq2_source: gyro
    q1_filter_tau_s: 0.1
    level1_law: robust
    eso_bandwidth_rad_s: 15.9
    eso_d_max_rad_s2: 40.0
    reaching_i_frac: 0.95
    lqr_q3_integral_weight: 40.0
    lqr_velocity_filter_tau_s: 0.0
    sta_k1: [3.8, 3.5]
    sta_k2: [7.2, 6.1]
    sta_v_max_rad_s2: 40.0
    arm_first_q3_min_deg: -130.0
    arm_first_q3_max_deg: -110.0
    arm_first_i_max_a: 1.85
    wheel_joints: [wheel_left, wheel_right]
    arm_joints: [arm_left, arm_right]
