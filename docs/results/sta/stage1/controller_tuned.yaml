# Tuned by `wheelarm tune` from sta_start.yaml: the design with the best Monte Carlo
# objective (success rate, wheel travel, peak current) on seed 3, N = 200 per evaluation,
# 20 generations of 8, mismatch U(1 -/+ 0.1), sensor noise, deadline 15 s.
# Held out (seed 1, N = 1000): this design 89.0 % (95 % CI 86.9-90.8 %),
# the starting design 88.1 % (95 % CI 85.9-90.0 %).
# Searched: q_lq[0], q_lq[1], q_lq[2], q_lq[3], q_lq[4], q_lq[5], r_lq[0], r_lq[1],
# switch_theta_g_deg, switch_q3_deg, switch_dq2_deg_s, sta_k1[0], sta_k1[1], sta_k2[0],
# sta_k2[1].
# Load with --ros-args --params-file <this file>, or wheelarm robustness --controller.
/**:
  ros__parameters:
    robot_params_file: ''
    rate_hz: 100.0
    autostart: true
    lambda1: 4.0
    lambda2: 2.0
    lambda3: 1.0
    k1: 3.0
    k2: 3.0
    c: 1.0
    p_diag: [40.0, 1.0]
    p_rotation_rad: 0.031415926535897934
    switch_enabled: true
    switch_theta_g_deg: 7.026
    switch_q3_deg: 10.05
    switch_dq2_deg_s: 30.47
    q_lq: [3.857, 9.393, 3.225, 34.53, 1.007, 2.552]
    r_lq: [38.24, 13.02]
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
    level1_law: super_twisting
    eso_bandwidth_rad_s: 0.0
    eso_d_max_rad_s2: 40.0
    reaching_i_frac: 0.95
    lqr_q3_integral_weight: 0.0
    lqr_velocity_filter_tau_s: 0.0
    sta_k1: [3.986, 1.723]
    sta_k2: [9.701, 15.14]
    sta_v_max_rad_s2: 40.0
    wheel_joints: [wheel_left, wheel_right]
    arm_joints: [arm_left, arm_right]
