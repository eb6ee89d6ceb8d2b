# One push SIP planned: an unripe neighbour moved out of the funnel's way along its stem's arc.
# Points are in the plan report's header.frame_id.

string fruit_id                     # detection id of the pushed fruit (unripe_<j>)
string direction_name               # v1: along the row (x), v2: across it (y)
geometry_msgs/Vector3 direction     # u_p, the unit pushing direction (its sign says which way)
float64 displacement                # s, the chord the fruit travels (m)
geometry_msgs/Point position        # P_p, the fruit centre before the push
geometry_msgs/Point root            # its stem's root on the table top
float64 stem_length                 # L_stem (m)
float64 theta_0                     # the stem's angle from the vertical before the push (rad)
float64 d_theta                     # the angle the push turns the stem by (rad)
# P*, the fruit after the push: centre, orientation with +z along the stem towards its root
# (the detections' pose convention).
geometry_msgs/Pose pushed_pose
geometry_msgs/Point contact_point   # the via-point where the gripper meets the fruit
geometry_msgs/Point release_point   # the via-point where it lets go
