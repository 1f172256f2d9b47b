"""Trajectories without ROS: metrics (pure functions) and trajectory files (TUM, KITTI)."""
