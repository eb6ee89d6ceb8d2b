"""ROS 2 nodes: thin adapters between messages and the numeric core (one class each)."""
