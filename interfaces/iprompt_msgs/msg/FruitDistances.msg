# Table I for one fruit of a pick: the horizontal distance between the gripper and the fruit while the
# gripper was at the fruit's altitude.

uint8 ROLE_TARGET = 0
uint8 ROLE_NEIGHBOUR = 1

string fruit_id            # the simulation's fruit id (the scene file's)
uint8 role
bool ripe
bool reached               # the gripper reached the fruit's altitude; else d_min, d_max are NaN
float64 d_min              # m
float64 d_max              # m
bool contact               # 0 < d_min <= r_f_max + r_g_max (the pick report's contact_radius)
uint32 samples             # simulation steps at the fruit's altitude
float64 max_displacement   # largest distance of the fruit from its rest position during the pick (m)
