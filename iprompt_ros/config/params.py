"""Planner parameters: the planner's and planner_node's own, each declared once.

The planner's are in ``config/planner.yaml``, planner_node's own in ``config/planner_node.yaml``;
each is declared once with its type, range and description.

The declarations are the dataclasses' fields (:func:`iprompt_ros.config.declarations.param`); the
values are in the YAML files only (the rule of :mod:`iprompt_ros.config.declarations`). The core,
the ROS nodes (one ROS parameter per field, with the description and range below) and the
simulation read the same ones.

Dotted names: a field ``link1_length`` of the ``arm`` group is the ROS parameter
``arm.link1_length``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from iprompt_ros.config.declarations import (NodeDeclaration, ParameterSet, Part, group, groups,
                                             load_parameter_file, param, validate)
from iprompt_ros.config.declarations import describe as _describe
from iprompt_ros.errors import ParameterError

__all__ = ['ArmParams', 'GripperParams', 'ProMPParams', 'DemoParams', 'SIPParams', 'TimingParams',
           'ClosedLoopParams', 'PlannerParams', 'PlannerNodeParams', 'GROUPS', 'PLANNER_NODE',
           'ArmMountParams', 'AllocationParams', 'RobotArmsParams', 'ALLOCATOR_NODE',
           'describe', 'load_parameter_file']


@dataclass(frozen=True)
class ArmParams:
    """SCARA PRR arm: prismatic z joint, then shoulder and elbow revolute joints about z."""

    joint_names: tuple[str, str, str] = param('Names of the z, shoulder and elbow joints')
    link1_length: float = param('l1, shoulder to elbow (m)', 1e-3, 10.0)
    link2_length: float = param('l2, elbow to wrist (m)', 1e-3, 10.0)
    gripper_length: float = param('Wrist to gripper frame, along link 2 (m)', 0.0, 10.0)
    base_offset: tuple[float, float, float] = param('Gripper frame at q = 0 minus link terms (m)',
                                                    -10.0, 10.0)
    position_min: tuple[float, float, float] = param('Lower joint limits (m, rad, rad)',
                                                     -10.0, 10.0)
    position_max: tuple[float, float, float] = param('Upper joint limits (m, rad, rad)',
                                                     -10.0, 10.0)
    velocity_max: tuple[float, float, float] = param('Joint speed limits (m/s, rad/s, rad/s)',
                                                     1e-6, 100.0)
    acceleration_max: tuple[float, float, float] = param('Joint acceleration limits', 1e-6, 1000.0)
    elbow: int = param('IK branch: +1 elbow angle >= 0, -1 the mirror', choices=(1, -1))
    home_position: tuple[float, float, float] = param('Cartesian start of the first pick (m)',
                                                      -10.0, 10.0, read_only=True)

    def __post_init__(self) -> None:
        validate(self, 'arm')
        if len(set(self.joint_names)) != 3 or not all(self.joint_names):
            raise ParameterError(f'arm.joint_names must be 3 distinct names, got '
                                 f'{self.joint_names!r}')
        if np.any(np.asarray(self.position_min) >= np.asarray(self.position_max)):
            raise ParameterError(f'arm.position_min {self.position_min} must be below '
                                 f'arm.position_max {self.position_max} for every joint')


@dataclass(frozen=True)
class GripperParams:
    """Funnel gripper, swallowing a fruit from below."""

    opening_radius: float = param('r_g_max, radius of the funnel opening (m)', 1e-4, 1.0)
    fruit_radius_max: float = param('r_f_max, largest fruit radius (m)', 1e-4, 1.0)

    def __post_init__(self) -> None:
        validate(self, 'gripper')


@dataclass(frozen=True)
class ProMPParams:
    """The two-phase ProMP: MP1 (reach) over [0, t1), MP2 (push and pick) over [t1, T]."""

    duration: float = param('T, duration of the demonstrations (s)', 1e-3, 100.0)
    switch_time: float = param('t1, time where MP1 hands over to MP2 at p_bs (s)', 0.0, 100.0)
    mp1_n_basis: int = param('Basis functions of MP1', 2, 50)
    mp1_width: float = param('Width h of the MP1 Gaussian basis (phase^2)', 1e-6, 10.0)
    mp2_n_basis: int = param('Basis functions of MP2', 2, 50)
    mp2_width: float = param('Width h of the MP2 Gaussian basis (phase^2)', 1e-6, 10.0)
    mp2_grow_basis: bool = param('Give MP2 at least one basis function per via-point')
    regularisation: float = param('lambda of Eq. (3)', 0.0, 1.0)
    weight_prior_variance: float = param('Added to the diagonal of the learnt Sigma_w (m^2)',
                                         0.0, 1.0)
    n_steps: int = param('Samples of the planned path over [0, T]', 10, 100000)
    desired_variance: float = param('Sigma_x* at start, p_bs, below-target and target (m^2)',
                                    1e-14, 1.0)
    push_variance: float = param('Sigma_x* at the pushing via-points (m^2)', 1e-14, 1.0)
    approach_offset: float = param('p_bs = p_ts - [0, 0, offset] (m)', 1e-3, 1.0)
    below_target_margin: float = param('Extra clearance of the below-target point (m)', 0.0, 0.1)

    def __post_init__(self) -> None:
        validate(self, 'promp')
        if not 0.0 < self.switch_time < self.duration:
            raise ParameterError(f'promp.switch_time t1 = {self.switch_time} must lie in (0, T) '
                                 f'with T = promp.duration = {self.duration}')


@dataclass(frozen=True)
class DemoParams:
    """Synthetic demonstrations (Sect. III): nominal paths and their noisy samples."""

    n_nominal: int = param('Nominal paths, one per end point', 1, 1000)
    n_samples: int = param('Noisy samples of each nominal path', 1, 1000)
    end_std: float = param('Std of a sample end point about its nominal end (m)', 0.0, 1.0)
    radius: float = param('Distance of the nominal end points from the goal (m)', 1e-4, 1.0)
    layout: str = param('End points on a sphere or on the paper\'s horizontal circle',
                        choices=('sphere', 'circle'))
    seed: int = param('Seed of the end-point noise', 0, 2**31 - 1)

    def __post_init__(self) -> None:
        validate(self, 'demos')


@dataclass(frozen=True)
class SIPParams:
    """Stochastically-driven Interactive Planner (Algorithm 1)."""

    pushing: bool = param('Plan pushes (false: condition only at start, p_bs and target)')
    cluster_radius: float = param('r of the radius nearest neighbours search (m)', 1e-4, 10.0)
    level_tolerance: float = param('|dz| below which two fruits are at quasi-equal level (m)',
                                   0.0, 1.0)
    push_overlap: float = param(
        'How far the gripper rim presses into a pushed fruit (m, paper: 0)', 0.0, 0.03)
    signed_inclination: bool = param('theta_0 negative for a stem leaning against u_p (paper: '
                                     'unsigned)')
    strategy: str = param('Which fruits to push, where and how far: geometric (those in the '
                          'funnel\'s swept volume, docs/reading.md) or paper (Algorithm 1 as '
                          'printed)', choices=('geometric', 'paper'))
    occlusion_margin: float = param('geometric: a fruit whose centre comes within r_g_max plus '
                                    'this of the funnel\'s axis is in its way (m)', -0.02, 0.05)
    low_occlusion_margin: float = param(
        'geometric: occlusion_margin for a fruit wholly below the target (its centre more than '
        '2 r_f_max under the target\'s), which the rising rim meets first (m)', -0.02, 0.05)
    clearance_margin: float = param('geometric: a pushed fruit clears the funnel\'s column by '
                                    'this (m)', 0.0, 0.05)
    max_swing: float = param('geometric: largest swing of a pushed stem (rad)', 0.02, 1.5)
    passages: bool = param('geometric: rise through a gap in a level of fruits in the way when '
                           'there is one, instead of pushing them')
    passage_margin: float = param(
        'geometric: a passage keeps fruits this far clear of the rim (m)', -0.03, 0.05)

    def __post_init__(self) -> None:
        validate(self, 'sip')


@dataclass(frozen=True)
class TimingParams:
    """How the planned joint path is timed (docs/reading.md, "Timing")."""

    mode: str = param('optimal: as fast as the joint limits and the speed caps allow (TOPP-RA on '
                      'the path); uniform: the paper\'s per-phase stretch of the nominal timing',
                      choices=('optimal', 'uniform'))
    push_speed_max: float = param('optimal: largest gripper speed from p_bs to the target, '
                                  'through the pushes (m/s)', 0.01, 10.0)
    target_speed_max: float = param('optimal: largest gripper speed on reaching the target (m/s, '
                                    '0: at rest)', 0.0, 10.0)
    junction_refinement: int = param('optimal: grid steps of the timing in each of the last two '
                                     'sample intervals before p_bs, where MP1 meets MP2 at an '
                                     'angle', 1, 64)

    def __post_init__(self) -> None:
        validate(self, 'timing')


@dataclass(frozen=True)
class ClosedLoopParams:
    """Re-planning while a pick executes.

    See :mod:`iprompt_ros.behaviour.closed_loop`; the paper leaves it as future work.
    """

    enabled: bool = param('Re-plan from the arm\'s state when detections show a fruit back in the '
                          'funnel\'s way or the target moved')
    max_replans: int = param('Most re-plans in one pick', 0, 10)
    period: float = param('Time between two detections that are checked (s)', 1e-3, 1.0)
    target_tolerance: float = param('The target moved more than this from where the plan aims: '
                                    're-plan (m)', 1e-4, 0.1)
    fruit_tolerance: float = param('A fruit still to be pushed moved more than this from where '
                                   'the plan meets it, or a fruit in the way moved this far from '
                                   'where the plan left it: re-plan (m)', 1e-4, 0.1)
    intrusion_margin: float = param('A fruit is in the way when the rest of the path rises past '
                                    'its centre within r_g_max plus this (m)', -0.02, 0.05)
    freeze_distance: float = param('No re-plan once the opening is within this below the '
                                   'target\'s centre: the target is entering (m)', 0.0, 0.2)
    replan: str = param('rest: MP2 re-conditioned from the arm\'s position; fresh: a whole new '
                        'plan from it', choices=('rest', 'fresh'))
    match_distance: float = param('Detections name fruits by their order: each is matched by '
                                  'position to a fruit the pick knows, at most this far from '
                                  'where that fruit was at the last check (m)', 1e-3, 0.2)
    blend_time: float = param('A re-plan starts at the arm\'s joint position and velocity and '
                              'blends into the new plan over this long (s): a plan made from '
                              'rest, spliced on mid-motion, asked more effort than the joints '
                              'have (0: no blend)', 0.0, 2.0)
    uncertainty_sigmas: float = param('A fruit counts as moved only beyond its tolerance plus '
                                      'this many sigmas of the two estimates compared (the '
                                      'plan\'s and the latest, Scene.sigmas): jitter of fused '
                                      'detections is no move (0: the estimates taken as exact)',
                                      0.0, 10.0)

    def __post_init__(self) -> None:
        validate(self, 'closed_loop')


@dataclass(frozen=True)
class TrackingParams:
    """Detections fused over frames into one estimate per fruit (perception.tracker).

    And what the planner does with the estimates' uncertainty.
    """

    process_noise: float = param('How far a hanging fruit may wander unseen, one sigma per '
                                 'square root of a second (m/s^0.5): the growth of its '
                                 'covariance between frames', 0.0, 1.0)
    gate: float = param('A detection is matched to a fruit within this many sigmas of the '
                        'fruit\'s estimate (Mahalanobis distance)', 0.5, 100.0)
    min_gate: float = param('... or within this distance, whatever the sigmas say (m)', 0.0, 0.1)
    jump_gate: float = param('A detection matched to no fruit is a fruit that moved (a push) when '
                             'a fruit not detected in this frame was within this distance (m): '
                             'it keeps its name and takes the new position (0: never)', 0.0,
                             0.1)
    confirm: int = param('Detections of a fruit before it is planned on', 1, 100)
    forget_after: float = param('A fruit not detected for this long is forgotten (s)', 0.0, 3600.0)
    ripeness_error: float = param('How often the detector calls ripeness wrong: the weight of '
                                  'each detection\'s vote', 1e-6, 0.499)
    ripeness_memory: float = param('Largest log-odds of a fruit\'s ripeness: a long-seen fruit '
                                   'still changes its class after this much evidence', 0.1, 1000.0)
    max_target_sigma: float = param('A pick whose target\'s estimate is less sure than this (its '
                                    'largest sigma, m) is refused with the reason, not attempted '
                                    'blind', 0.0, 1.0)
    target_rise_sigmas: float = param('The plan ends this many sigmas of the target\'s estimate '
                                      'above it: the funnel\'s beams stop the rise once the fruit '
                                      'is inside, so a fruit estimated low is still swallowed (0: '
                                      'aim at the estimate)', 0.0, 10.0)

    def __post_init__(self) -> None:
        validate(self, 'tracking')


@dataclass(frozen=True)
class PlannerParams(ParameterSet):
    """Every parameter of the planner, grouped as in ``config/planner.yaml``."""

    CONFIG = 'planner.yaml'
    NODE = 'planner_node'

    arm: ArmParams = group()
    gripper: GripperParams = group()
    promp: ProMPParams = group()
    demos: DemoParams = group()
    sip: SIPParams = group()
    timing: TimingParams = group()
    closed_loop: ClosedLoopParams = group()
    tracking: TrackingParams = group()
    frame_id: str = param('Frame of the detections and the plan')

    def __post_init__(self) -> None:
        validate(self)
        if not self.frame_id:
            raise ParameterError(f'frame_id must be a non-empty string, got {self.frame_id!r}')


#: The planner's groups: name -> dataclass.
GROUPS: dict[str, type] = groups(PlannerParams)


@dataclass(frozen=True)
class PlannerNodeParams(ParameterSet):
    """planner_node's own parameters (``config/planner_node.yaml``), beside the planner's."""

    CONFIG = 'planner_node.yaml'
    NODE = 'planner_node'

    table_top_z: float = param('Height z_tt of the table-top plane in frame_id (m)', -10.0, 10.0)
    max_fruits: int = param('Detections beyond this count are refused whole', 1, 10_000_000)
    sync_tolerance: float = param('Largest stamp difference of a ripe/unripe pair (s)', 0.0, 1e6)
    detections_reliability: str = param('QoS reliability of the detection subscriptions: '
                                        'best_effort takes a camera driver\'s sensor-data '
                                        'publisher and a reliable one; reliable loses nothing '
                                        'from a reliable publisher (the simulation, the '
                                        'allocator: a synchronous clock waits for every frame)',
                                        choices=('best_effort', 'reliable'), read_only=True)
    detections_input: str = param('poses: the ripe and unripe PoseArray pair, each frame planned '
                                  'on as it is; detection3d: vision_msgs/Detection3DArray on '
                                  '``detections``, fused over frames per fruit by the tracker '
                                  '(``tracking.*``) and planned on the fused estimates',
                                  choices=('poses', 'detection3d'), read_only=True)
    plan_on_detections: bool = param('Plan (and publish) the next pick on every detection pair')
    action_name: str = param('FollowJointTrajectory action server that executes the plans',
                             read_only=True)
    goal_time_tolerance: float = param('Allowed lateness of the goal at its end (s)', 0.0, 1e6)
    server_timeout: float = param('How long a pick waits for the action server (s; the node keeps '
                                  'serving meanwhile)', 0.0, 60.0)
    detections_timeout: float = param('How long pick_next waits for detections stamped after the '
                                      'last pick ended (s; the node keeps serving meanwhile)',
                                      0.0, 60.0)
    feedback_timeout: float = param('A goal without feedback, joint_states or (use_sim_time) '
                                    '/clock this long (wall s) means the controller is gone: the '
                                    'pick fails', 0.05, 1e6)
    gripper_timeout: float = param('How long a ~/pick waits, once its trajectory ended, for the '
                                   'gripper\'s report of the attempt on gripper/report (wall s): '
                                   'without one the pick fails GRIPPER_SILENT; 0: the arm has no '
                                   'gripper that reports, and a trajectory that finished counts '
                                   'as a pick', 0.0, 60.0)
    markers_period: float = param('Least time between two planned_path marker arrays (s; wall '
                                  'time, or the simulation\'s on a synchronous clock)', 0.0, 1e6)
    answer_time: float = param('On a synchronous simulation\'s clock (real_time_factor 0): the '
                               'time a plan takes to answer, in simulated s; a goal starts that '
                               'long after the moment it was asked for (0: at once)', 0.0, 10.0)
    answer_time_measured: bool = param('On a synchronous clock, take each plan\'s measured time '
                                       'as its answer time instead (figures on the simulation\'s '
                                       'clock then move with the machine\'s load)')
    plan_tolerance: float = param('Largest distance of the executed path from any via-point, the '
                                  'target included (m): a plan that misses by more is refused, '
                                  'not executed', 1e-6, 0.1)
    plan_memory_limit: float = param('Largest memory of one plan\'s arrays (MiB), estimated from '
                                     'the parameters before planning: sets and plans beyond it '
                                     'are refused', 1.0, 65536.0)
    plan_work_limit: float = param('Largest work of one plan (GFLOP), estimated like '
                                   'plan_memory_limit', 1e-3, 1000.0)
    overlap_tolerance: float = param('How far two detected fruits may overlap (m): centres closer '
                                     'than 2 gripper.fruit_radius_max minus this are refused as '
                                     'impossible', 0.0, 1.0)
    max_detection_age: float = param('Detections stamped longer ago than this (s, node clock) are '
                                     'refused as stale', 1e-3, 3600.0)
    max_clock_skew: float = param('Detections stamped further than this in the future of the '
                                  'node\'s clock (s) are refused', 0.0, 3600.0)
    scene: str = param('Name of the scene being picked: a label every plan report carries (the '
                       'planner plans on the detections); harvester_sim_node\'s scene, or a row '
                       'name')
    detection_frame: str = param('Frame of detections to take through the static transform below '
                                 '(e.g. a camera\'s); empty: none')
    detection_translation: tuple[float, float, float] = param('Position of detection_frame\'s '
                                                              'origin in frame_id [x, y, z] (m)')
    detection_rotation: tuple[float, float, float, float] = param('Orientation of detection_frame '
                                                                  'in frame_id, a unit quaternion '
                                                                  '[x, y, z, w]')

    def __post_init__(self) -> None:
        validate(self)


#: Every parameter of planner_node: the planner's and its own.
PLANNER_NODE = NodeDeclaration('planner_node', (Part(PlannerParams), Part(PlannerNodeParams)))


@dataclass(frozen=True)
class ArmMountParams:
    """The robot's arms (the paper's Thorvald carries two, side by side along the row)."""

    count: int = param('Arms simulated and planned for: 1, the single arm at the robot frame\'s '
                       'origin under the single-arm names (no namespace); 2, the arms below',
                       1, 2, read_only=True)
    names: tuple[str, ...] = param('Name (ROS namespace) of each arm of a two-arm robot',
                                   read_only=True)
    mount_x: tuple[float, ...] = param('Position of each arm\'s base along the row, robot frame '
                                       '(m)', -10.0, 10.0, read_only=True)
    mount_y: float = param('Position of the arms\' bases across the row, robot frame (m)',
                           -10.0, 10.0, read_only=True)
    mount_z: float = param('Height of the arms\' bases, robot frame (m)', -10.0, 10.0,
                           read_only=True)
    mirrored: str = param('The arm (of names) whose elbow branch is mirrored (arm.elbow negated, '
                          'the elbow\'s limits mirrored), its elbow pointing away from the other '
                          'arm\'s; empty: none', read_only=True)

    def __post_init__(self) -> None:
        validate(self, 'arms')
        if not len(self.names) == len(self.mount_x) == 2:
            raise ParameterError(f'arms.names and arms.mount_x need 2 entries each, got '
                                 f'{len(self.names)} and {len(self.mount_x)}')
        if len(set(self.names)) != 2 or not all(n.isidentifier() for n in self.names):
            raise ParameterError(f'arms.names must be 2 distinct ROS names, got {self.names!r}')
        if self.mirrored and self.mirrored not in self.names:
            raise ParameterError(f'arms.mirrored {self.mirrored!r} is none of arms.names')


@dataclass(frozen=True)
class AllocationParams:
    """Who picks which fruit (:mod:`iprompt_ros.behaviour.allocation`)."""

    separation: float = param('Least gap between two arms\' footprints along the row (m)',
                              0.0, 2.0)
    max_attempts: int = param('Failed picks of one fruit by one arm after which it leaves it',
                              1, 100)
    pick_overhead: float = param('Seconds a pick takes beyond its travel (detect, lift, cut) in '
                                 'the travel-time model (s)', 0.0, 60.0)
    period: float = param('allocator_node: how often it allocates (wall s)', 0.01, 10.0)
    pick_timeout: float = param('allocator_node: a pick request unanswered or a pick without a '
                                'pick report this long (wall s): its planner is silent, its arm '
                                'given nothing until it answers again', 0.1, 600.0)

    def __post_init__(self) -> None:
        validate(self, 'allocation')


@dataclass(frozen=True)
class RobotArmsParams(ParameterSet):
    """The arms of the robot and their allocation (``config/arms.yaml``)."""

    CONFIG = 'arms.yaml'
    NODE = 'allocator_node'

    arms: ArmMountParams = group()
    allocation: AllocationParams = group()
    robot_frame: str = param('Frame of the robot (the detections of a two-arm robot)',
                             read_only=True)

    def __post_init__(self) -> None:
        validate(self)


#: Every parameter of allocator_node: the arms', the allocation's, and the planner's it models.
ALLOCATOR_NODE = NodeDeclaration(
    'allocator_node',
    (
        Part(RobotArmsParams),
        Part(
            PlannerParams,
            only=(
                'arm',
                'gripper',
                'promp.approach_offset',
                'timing.push_speed_max',
                'sip.cluster_radius',
            ),
            read_only=('arm', 'gripper', 'promp', 'timing', 'sip'),
        ),
    ),
)


def describe(name: str) -> dict[str, Any]:
    """Return description, range and choices of a dotted planner parameter.

    They are what its ROS parameter descriptor holds.
    """
    return _describe(PlannerParams, name)
