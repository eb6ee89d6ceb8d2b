# One pick of harvester_sim_node (~/pick_report, transient local): its outcome and Table I.
# header.stamp is when the pick was decided (simulation time).

string OUTCOME_CUT = "cut"                    # swallowed, still inside at the cut, cut into the punnet
string OUTCOME_NOT_DETECTED = "not_detected"  # the target never entered the funnel
string OUTCOME_ESCAPED = "escaped"            # inside at the detection, out of the funnel at the cut
string OUTCOME_ABORTED = "aborted"            # stopped (preempted, canceled, a tolerance violated)

std_msgs/Header header
string scene                         # the simulation's scene parameter (bundled name or file path)
string target_id                     # the fruit picked for; empty when none was named or swallowed
string outcome                       # one of OUTCOME_*
bool success                         # outcome is cut
# success, no other fruit in the funnel and the target knocked no further than knock_tolerance
bool clean
float64 knock_tolerance              # m
float64 target_displacement          # how far the target was pushed before it was swallowed (m; NaN: not)
float64 target_max_displacement      # largest distance of the target from its rest position (m)
string[] others_inside               # fruits other than the target the funnel's sensors saw inside
builtin_interfaces/Time start_time   # the pick's start (simulation time)
float64 detect_after                 # s from the start to the detection in the funnel; NaN: none
float64 cut_after                    # s from the start to the cut; NaN: none
float64 execution_time               # s from the start to the end of the pick
float64 cycle_time                   # the pick's cycle time (s); NaN: not measured
uint32 punnet_count                  # fruits in the punnet after the pick
float64 contact_radius               # r_f_max + r_g_max, Table I's contact distance (m)
# Every fruit hanging at the pick's start, in the scene's order. harvester_sim_node publishes its
# detections in that order too, so the i-th ripe fruit here is the planner's ripe_<i> and the j-th
# unripe one its unripe_<j>.
FruitDistances[] fruits
