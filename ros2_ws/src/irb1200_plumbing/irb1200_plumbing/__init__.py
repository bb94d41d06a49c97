"""The cell's ROS plumbing, shared by every node package and free of any robot model."""
