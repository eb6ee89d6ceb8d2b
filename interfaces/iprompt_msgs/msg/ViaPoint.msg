# A point the two ProMPs were conditioned on, in time order (header.frame_id of the plan report).

string KIND_START = "start"                 # g_{t-1}, where the pick starts
string KIND_APPROACH = "approach"           # p_bs, below the target
string KIND_CONTACT = "contact"             # where a push meets its fruit (fruit_id)
string KIND_RELEASE = "release"             # where a push lets go of it (fruit_id)
string KIND_PASS_LOW = "pass_low"           # a passage: under a level of fruits in the way, beside them
string KIND_PASS_HIGH = "pass_high"         # ... and straight above, over the level (fruit_id: ids+ids)
string KIND_BELOW_TARGET = "below_target"   # just below the target, after the pushes
string KIND_TARGET = "target"               # p_ts, the target

string kind                                 # one of KIND_*
string fruit_id                             # the pushed fruit for contact and release, the level's
                                            # fruits joined by + for a passage, else empty
geometry_msgs/Point position
builtin_interfaces/Duration time_from_start # when the mean path should pass it (execution time)
float64 error                               # distance of the mean path from it at that time (m)
float64 executed_error                      # distance of the executed path (the planned joints after
                                            # clipping, through forward kinematics) at that time, at
                                            # least error (m); planner_node's plan_tolerance bounds it
