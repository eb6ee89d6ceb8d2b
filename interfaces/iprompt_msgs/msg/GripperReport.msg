# What the gripper saw of one pick attempt (topic gripper/report, in the arm's namespace).
# A real gripper/cutter node publishes it after each attempt; harvester_sim_node publishes the
# simulated one. planner_node's ~/pick action ends on it: a trajectory that finished is no pick
# unless its gripper reports the fruit cut.

string OUTCOME_CUT = "cut"          # a fruit was cut into the punnet
string OUTCOME_MISSED = "missed"    # no fruit was cut: none entered the gripper, or it left before the cut
string OUTCOME_ABORTED = "aborted"  # the attempt stopped before the cut (the arm stopped, a reset)

std_msgs/Header header              # stamp: when the attempt ended, on the graph's clock
string outcome                      # one of OUTCOME_*
string message                      # in words
string fruit_id                     # the fruit the gripper cut, when it knows ('' otherwise)
uint32 punnet_count                 # fruits in the punnet after the attempt
