"""iprompt_ros: Interactive ProMP planning to push occluding fruits, with ROS 2 nodes around it.

The numeric core imports no ROS: :mod:`promp` (ProMP, Eqs. (1)-(7)), :mod:`demonstrations` (Sect.
III), :mod:`sip` (Algorithm 1), :mod:`kinematics` (SCARA PRR), :mod:`scene` (fruits and stems) and
:mod:`planner` (Algorithm 2, the whole plan).
"""

__version__ = '0.1.0'
