"""wheelarm_control: the transformation controller of the wheel-arm robot.

The math (model, sliding-mode control, LQR, stability analysis, supervisor,
estimator) is plain numpy and never imports ROS; the node adapts it to topics.
"""
