# Motor currents for the wheel-arm robot, the paper's input u = [u1, u2].
# Left and right motors of a pair get the same current (planar motion).

# Controller modes.
uint8 MODE_IDLE = 0   # not commanding: currents are zero
uint8 MODE_SMC = 1    # sliding-mode transformation controller, Eq. (11)
uint8 MODE_LQR = 2    # linear state feedback near the upright target, Eq. (27)
uint8 MODE_FAULT = 3  # a fault was detected: currents are zero until reset

# stamp: the control period this command belongs to (ROS time, sim time if used).
std_msgs/Header header

float64 arm_current_a    # u1: arm motor current [A], each arm motor
float64 wheel_current_a  # u2: wheel motor current [A], each wheel motor
uint8 mode               # one of MODE_*
