"""rclpy nodes, message conversion and bag tools of vspeed_ros."""
