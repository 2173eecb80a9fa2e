"""The shimmy detector's engine: the watch of applied hits on the Imu stream, without ROS."""
