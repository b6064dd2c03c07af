"""The ROS side of wheelarm_control: the controller node and what only it uses (rclpy).

Every other module of the package is pure and imports without rclpy
(``test/test_packaging.py`` checks it).
"""
