# allocator_node's decisions (~/allocation, transient local): which arm picks which ripe fruit
# (iprompt_ros/allocation.py). Published whenever a decision or an arm's activity changes.
# header.stamp: the allocation's time (simulation time); header.frame_id: the robot frame, the
# frame of every position here.

std_msgs/Header header
ArmActivity[] arms                   # every arm of the robot, left to right as mounted
AllocationDecision[] decisions       # one per ripe fruit hanging or being picked
string[] picked                      # fruits cut so far, in the order cut (the allocator's ids)
# Fruits were seen, every arm is idle and nothing was started: nothing happens until something
# changes (a fruit appears, a planner comes back). Every fruit left is out of reach, failed on
# too often, or waits for an arm whose planner is gone.
bool finished
