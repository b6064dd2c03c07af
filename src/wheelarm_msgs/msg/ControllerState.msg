# The controller's view of one control period: estimate, sliding variables,
# mode and health. Published with every MotorCommand.

# Controller modes (same values as MotorCommand.MODE_*).
uint8 MODE_IDLE = 0
uint8 MODE_SMC = 1
uint8 MODE_LQR = 2
uint8 MODE_FAULT = 3

std_msgs/Header header
uint8 mode

# State estimate x = [q, dq]: q = [q1 body pitch, q2 wheel angle, q3 arm angle].
float64[3] q_rad       # [rad]
float64[3] dq_rad_s    # [rad/s]

# Whole-body angle, Eq. (3)-(4).
float64 theta_g_rad       # [rad]
float64 dtheta_g_rad_s    # [rad/s]

# Sliding variables, Eq. (7): s1 = lambda1 theta_g + lambda2 dtheta_g + dq2, s2 = lambda3 q3 + dq3.
float64 s1   # [rad/s]
float64 s2   # [rad/s]
float64 det_b   # det B, Eq. (13) [rad/(s^2 A)]^2; NaN when not computed (LQR, IDLE)

# Commanded currents [A] (after saturation) and whether saturation clipped them.
float64 arm_current_a
float64 wheel_current_a
bool saturated

float64 switch_time_s    # time of the SMC -> LQR switch since start [s]; NaN before it
float64 compute_time_s   # wall time spent computing this control step [s]

# Empty unless mode == MODE_FAULT: why the controller faulted.
string fault_reason
