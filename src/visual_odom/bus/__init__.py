"""ROS 2 plumbing shared by every node: topics and QoS, message conversions, the image codec,
the ground-truth buffer and the Fast DDS set-up."""
