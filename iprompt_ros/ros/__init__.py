"""The ROS 2 side: message conversions and parameter declarations shared by the nodes."""
