"""Offline command-line tools of vspeed_ros (estimate, calibrate, simulate, ...)."""
