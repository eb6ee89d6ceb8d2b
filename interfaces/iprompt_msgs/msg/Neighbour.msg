# A fruit of the target's cluster C_p (the neighbours within the cluster radius, and, with the geometric
# strategy, every fruit in the funnel's way) and what the Stochastically-driven Interactive Planner (SIP)
# decided about it.

# Which subset of C_p the fruit is in. S_d, S_p and S_t hold the fruits within r_g of the target along
# the row (|d . i| <= r_g), split by altitude.
uint8 ROLE_BOTTOM = 0   # S_d: below the target, in the funnel's way up; SIP decides about it
uint8 ROLE_PLANE = 1    # S_p: about level with the target
uint8 ROLE_TOP = 2      # S_t: above the target
uint8 ROLE_ASIDE = 3    # in no subset: further than r_g from the target along the row

# SIP's decision about a bottom fruit (paper) or a fruit in the funnel's way (geometric).
string ACTION_PUSH = "push"        # pushed out of the way (see the plan's pushes)
string ACTION_CLEAR = "clear"      # its stem already leaves the funnel's way (d_theta <= 0), or
                                   # (geometric) it is not in the funnel's way: left alone
string ACTION_DROPPED = "dropped"  # left out by SubsetOPT (paper)
string ACTION_OFF = "off"          # pushing is switched off (sip.pushing false)
string ACTION_PASSED = "passed"    # the opening rises through a gap beside it (geometric; the via-points
                                   # pass_low, pass_high)
string ACTION_BLOCKED = "blocked"  # in the funnel's way and no push clears it: not pickable cleanly

string fruit_id         # detection id, as in the plan's target_id: ripe_<i> or unripe_<j>
uint8 role
bool selected           # in S_d*, the bottom fruits SubsetOPT kept (geometric: in the funnel's way)
string action           # one of ACTION_*, empty for the other roles (SIP decides nothing there)
string reason           # why, in words
float64 theta_0         # the stem's angle from the vertical (rad); NaN for the other roles
bool stem_occludes      # the stem crosses the funnel's way up
