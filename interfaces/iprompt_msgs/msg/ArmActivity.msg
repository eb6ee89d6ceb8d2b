# What one arm of the robot is doing, as allocator_node drives it.

string IDLE = "idle"               # free, where its last move ended
string STARTING = "starting"       # given a fruit; its planner is being asked for the pick
string PICKING = "picking"         # its planner took the pick; the pick report is awaited
string HOMING = "homing"           # sent home: it stood in the other arm's way, or had nothing to do

string name                        # the arm's namespace
string activity                    # one of the constants above
bool available                     # its planner's pick_next service is there
string fruit_id                    # the fruit it was given (starting, picking); else empty
geometry_msgs/Point position       # its gripper (m)
uint32 picked                      # fruits it cut so far
uint32 failed                      # its failed picks so far
