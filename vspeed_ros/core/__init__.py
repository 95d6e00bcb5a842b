"""
ROS-free algorithm core of vspeed_ros.

Everything in this package depends on numpy, OpenCV, SciPy, numba and
matplotlib only; it never imports rclpy or a ROS message type, so it can be
used and tested on any Python installation.

The stages of the data flow, bottom to top (a package of each; a module imports
only from its own stage and the stages its package docstring names under "May
import"): ``formats``, ``intake``, ``flow``, ``motion``, ``camera``,
``tracking``, ``output``, ``render``, ``pipeline``.
"""
