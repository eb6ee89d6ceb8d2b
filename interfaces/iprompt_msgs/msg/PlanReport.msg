# One plan of planner_node (~/plan_report): what it was made from, what SIP decided, the figures.
# header.stamp is also the stamp of the plan's planned_trajectory and planned_path; every point is in
# header.frame_id (the arm base).

std_msgs/Header header
string scene                              # name of the scene detected, when known; else empty
string target_id                          # detection id of the target (ripe_<i>)
builtin_interfaces/Time detections_stamp  # header stamp of the ripe detections it was planned on
geometry_msgs/Point start                 # g_{t-1}, where the pick starts
geometry_msgs/Point target                # p_ts, the target's centre
geometry_msgs/Point approach_point        # p_bs
float64 plan_time                         # wall time spent planning (s)
float64 answer_time                       # how long the arm waited for this plan on the
                                          # simulation's clock (s): plan_time in real time; on a
                                          # synchronous clock the modelled answer_time (s)
float64 duration                          # the trajectory's duration (s)
float64[] time_scales                     # how much MP1's and MP2's nominal timing was stretched
uint32 clipped_samples                    # samples clipped to the joint limits (0: none)
uint32 replan                             # 0: a pick's plan; k: the closed loop's k-th re-plan of it
string replan_reason                      # why it re-planned (target_moved:target (4.1 mm), ...)
string strategy                           # sip.strategy that decided: geometric or paper
float64 target_sigma                      # how unsure the target's estimate was: its largest
                                          # standard deviation (m); 0 for detections without a
                                          # covariance (a PoseArray pair, the truth)
string[] unsure_fruits                    # fruits whose estimate was less sure than
                                          # tracking.max_target_sigma: a ripe one is not picked
                                          # until more frames make it sure (Detection3DArray)
Neighbour[] neighbours                    # every fruit of C_p, nearest first (geometric: then the
                                          # fruits in the funnel's way beyond the cluster radius)
Push[] pushes                             # in the order the funnel meets them
ViaPoint[] via_points                     # in time order

# planner_node's counters since it started (each refusal is also logged, throttled by kind)
uint32 callback_errors                    # errors caught at a callback's boundary (logged, answered)
uint32 detections_refused                 # detection pairs refused (malformed, stale, impossible)
uint32 joint_states_refused               # joint_states that could not tell where the arm is
uint32 plans_refused                      # plans made but missing a via-point beyond plan_tolerance
uint32 parameters_refused                 # parameter sets refused
