"""ROS-free shared code and the rclpy helpers every node uses."""
