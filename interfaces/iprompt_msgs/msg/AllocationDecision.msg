# The allocation's word on one ripe fruit (iprompt_ros.allocation.Decision).

uint8 ASSIGNED = 0                 # the arm named works on it (started: from this allocation on)
uint8 OUT_OF_REACH = 1             # no arm reaches it and its approach point
uint8 TOO_CLOSE_TO_OTHER_ARM = 2   # its best arm would come within separation of another arm
uint8 FAILED_TOO_OFTEN = 3         # every arm reaching it failed on it max_attempts times
uint8 WAITING = 4                  # its best arm (named) is busy, or may take no fruit now

string fruit_id                    # the allocator's id: ripe_<k>, in the order first detected
geometry_msgs/Point position       # where it was last detected (m)
uint8 reason                       # one of the constants above
string arm                         # the arm it is assigned to, waits for or is kept from; or empty
float64 finish                     # estimated time that arm finishes it (s); NaN: none named
bool started                       # assigned by this allocation: the arm starts it now
uint32 failures                    # failed picks of it so far, by every arm
