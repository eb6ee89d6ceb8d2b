"""The paper's planner: ProMPs, SIP, SCARA kinematics, timing and the whole plan; no ROS.

Algorithm 2, bottom up:

:mod:`~iprompt_ros.planning.scene`
    The fruits and their stems, as data (:class:`Scene`, from YAML).
:mod:`~iprompt_ros.planning.sip`
    SIP (Algorithm 1): which neighbours to push, where, how far (:func:`plan_pushes`).
:mod:`~iprompt_ros.planning.promp`, :mod:`~iprompt_ros.planning.demonstrations`
    ProMPs (Eqs. (1)-(7)), learnt from the synthetic demonstrations of Sect. III and conditioned
    on via-points.
:mod:`~iprompt_ros.planning.plan_layout`
    How a plan's two ProMPs (reach, then push-and-pick) are laid out, prepared once per layout.
:mod:`~iprompt_ros.planning.kinematics`
    The SCARA PRR arm: forward, inverse, Jacobian, limits.
:mod:`~iprompt_ros.planning.time_scaling`, :mod:`~iprompt_ros.planning.timing`
    The joint path timed: scaled segment by segment (Sect. IV-B), or time-optimal.
:mod:`~iprompt_ros.planning.planner`
    :class:`IProMPPlanner`: the whole plan, a :class:`Plan` (:mod:`~iprompt_ros.planning.picking`,
    with the order of picks).
:mod:`~iprompt_ros.planning.blending`
    A re-plan started from the arm's state, position and velocity (:func:`start_from_state`).
:mod:`~iprompt_ros.planning.occlusion`, :mod:`~iprompt_ros.planning.tracking`,
:mod:`~iprompt_ros.planning.frames`
    Which fruits are in the funnel's way; which detection is which fruit; camera to arm frames.
:mod:`~iprompt_ros.planning.clusters`
    Seeded strawberry clusters by kind, in a tuning and a held-out split.
"""

from iprompt_ros.planning.blending import start_from_state
from iprompt_ros.planning.clusters import cluster_kind, occluded_cluster, split_seeds
from iprompt_ros.planning.demonstrations import Demonstrations, make_demonstrations
from iprompt_ros.planning.frames import FrameTransform
from iprompt_ros.planning.kinematics import ScaraKinematics
from iprompt_ros.planning.picking import Plan, next_target, pick_order
from iprompt_ros.planning.planner import IProMPPlanner
from iprompt_ros.planning.promp import Conditioning, ProMP
from iprompt_ros.planning.scene import Fruit, Scene, load_scene
from iprompt_ros.planning.sip import Push, SIPResult, plan_pushes
from iprompt_ros.planning.time_scaling import TimedJointPath, time_scale
from iprompt_ros.planning.timing import PathTiming, TimingLimits

__all__ = ['Conditioning', 'Demonstrations', 'FrameTransform', 'Fruit', 'IProMPPlanner',
           'PathTiming', 'Plan', 'ProMP', 'Push', 'SIPResult', 'ScaraKinematics', 'Scene',
           'TimedJointPath', 'TimingLimits', 'cluster_kind', 'load_scene', 'make_demonstrations',
           'next_target', 'occluded_cluster', 'pick_order', 'plan_pushes', 'split_seeds',
           'start_from_state', 'time_scale']
