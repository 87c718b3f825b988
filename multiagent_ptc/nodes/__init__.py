"""ROS 2 adapters over the core: leader, follower and recorder nodes (the only rclpy users)."""
