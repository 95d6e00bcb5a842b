"""
ROS-free algorithm core of vspeed_ros.

Everything in this package depends on numpy, OpenCV, SciPy, numba and
matplotlib only; it never imports rclpy or a ROS message type, so it can be
used and tested on any Python installation.
"""
