# The project's reference robot (copied unchanged from shared/spec/robot_reference.yaml).
# The project's reference robot: physical parameters, SI units.
# The paper does not print its robot's parameters (it cites its ref. [10]);
# only r = 0.2 m is given. This set is physically plausible (28.4 kg, DC motors
# with 150:1 arm and 30:1 wheel gearheads) and calibrated so that, with the
# paper's design lambda1=4, lambda2=2 and P = R diag(40,1) R^T (R = rot(pi/100)):
#   * Proposition 1 and all of Assumption 1 hold;
#   * the initial state (q1=pi/2, q3(0), qdot=0) lies on the boundary of the
#     region E at q3(0) = -76.7 deg, as the paper reports;
#   * theta_g(0) = 60 deg at q3(0) = -120 deg (beta1 = 4 beta2).
m1: 18.0       # main body mass [kg]
m2: 3.0        # rear wheel mass, each [kg]
m3: 1.2        # arm mass, each [kg]
m4: 1.0        # front wheel mass, each [kg]
J1: 0.942      # main body moment of inertia [kg m^2]
J2: 0.072      # rear wheel moment of inertia, each [kg m^2]
J3: 0.03025    # arm moment of inertia, each [kg m^2]
J4: 0.020      # front wheel moment of inertia, each [kg m^2]
r: 0.2         # wheel radius [m]
l1: 0.1956     # rear axle to main body COG [m]
l2: 0.275      # rear axle to arm COG [m]
L: 0.55        # arm length, rear axle to front axle [m]
n1: 150.0      # arm motor gear ratio [-]
n2: 30.0       # wheel motor gear ratio [-]
Kt1: 0.0302    # arm motor torque constant [N m/A]
Kt2: 0.0302    # wheel motor torque constant [N m/A]
g: 9.81        # gravity [m/s^2]
