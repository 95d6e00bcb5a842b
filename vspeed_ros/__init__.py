"""vspeed_ros: vehicle speed from a fixed traffic camera."""

__version__ = '0.1.0'
