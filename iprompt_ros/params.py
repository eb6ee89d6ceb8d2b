"""Planner parameters: typed, range-checked, read from ``config/planner.yaml``.

The YAML file is the single source of every default; the dataclasses here only say what each parameter
is, its type and its range, so that the core, the ROS nodes (which declare one ROS parameter per field,
with the description and range below) and the simulation all agree.

Dotted names: a field ``link1_length`` of the ``arm`` group is the ROS parameter ``arm.link1_length``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from iprompt_ros.bounded_yaml import YamlLimitError, load_yaml_file
from iprompt_ros.errors import ParameterError
from iprompt_ros.resources import config_path

INF = math.inf


def _p(description: str, low: float | None = None, high: float | None = None,
       choices: tuple[Any, ...] | None = None) -> Any:
    """Declare a parameter field: its description, closed range [low, high] or allowed choices."""
    return field(metadata={'description': description, 'low': low, 'high': high, 'choices': choices})


def check_value(name: str, value: Any, meta: Mapping[str, Any]) -> None:
    """Check one parameter's value against its declaration (``choices``, or finite within ``low`` and
    ``high``); raise ParameterError naming it."""
    if meta.get('choices') is not None:
        if value not in meta['choices']:
            raise ParameterError(f'{name} = {value!r} is not one of {meta["choices"]}')
        return
    values = np.atleast_1d(np.asarray(value))
    if values.dtype.kind in 'fiu':
        if not np.all(np.isfinite(values)):
            raise ParameterError(f'{name} = {value!r} is not finite')
        if meta.get('low') is not None and np.any(values < meta['low']):
            raise ParameterError(f'{name} = {value!r} is below its minimum {meta["low"]}')
        if meta.get('high') is not None and np.any(values > meta['high']):
            raise ParameterError(f'{name} = {value!r} is above its maximum {meta["high"]}')


def _check(group: str, obj: Any) -> None:
    """Check every field of ``obj`` against its declared range; raise ParameterError naming it."""
    for f in dataclasses.fields(obj):
        check_value(f'{group}.{f.name}', getattr(obj, f.name), f.metadata)


def _vector(name: str, value: Any, length: int = 3) -> tuple[float, ...]:
    try:
        array = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f'{name} must be {length} numbers, got {value!r}') from exc
    if array.shape != (length,):
        raise ParameterError(f'{name} must have {length} elements, got {array.size}')
    return tuple(float(v) for v in array)


@dataclass(frozen=True)
class ArmParams:
    """SCARA PRR arm: prismatic z joint, then shoulder and elbow revolute joints about z."""

    joint_names: tuple[str, str, str] = _p('Names of the z, shoulder and elbow joints')
    link1_length: float = _p('l1, shoulder to elbow (m)', 1e-3, 10.0)
    link2_length: float = _p('l2, elbow to wrist (m)', 1e-3, 10.0)
    gripper_length: float = _p('Wrist to gripper frame, along link 2 (m)', 0.0, 10.0)
    base_offset: tuple[float, float, float] = _p('Gripper frame at q = 0 minus link terms (m)', -10.0, 10.0)
    position_min: tuple[float, float, float] = _p('Lower joint limits (m, rad, rad)', -10.0, 10.0)
    position_max: tuple[float, float, float] = _p('Upper joint limits (m, rad, rad)', -10.0, 10.0)
    velocity_max: tuple[float, float, float] = _p('Joint speed limits (m/s, rad/s, rad/s)', 1e-6, 100.0)
    acceleration_max: tuple[float, float, float] = _p('Joint acceleration limits', 1e-6, 1000.0)
    elbow: int = _p('IK branch: +1 elbow angle >= 0, -1 the mirror', choices=(1, -1))
    home_position: tuple[float, float, float] = _p('Cartesian start of the first pick (m)', -10.0, 10.0)

    def __post_init__(self) -> None:
        for name in ('base_offset', 'position_min', 'position_max', 'velocity_max', 'acceleration_max',
                     'home_position'):
            object.__setattr__(self, name, _vector(f'arm.{name}', getattr(self, name)))
        names = tuple(str(n) for n in self.joint_names)
        if len(names) != 3 or len(set(names)) != 3 or not all(names):
            raise ParameterError(f'arm.joint_names must be 3 distinct names, got {self.joint_names!r}')
        object.__setattr__(self, 'joint_names', names)
        _check('arm', self)
        if np.any(np.asarray(self.position_min) >= np.asarray(self.position_max)):
            raise ParameterError(f'arm.position_min {self.position_min} must be below '
                                 f'arm.position_max {self.position_max} for every joint')


@dataclass(frozen=True)
class GripperParams:
    """Funnel gripper, swallowing a fruit from below."""

    opening_radius: float = _p('r_g_max, radius of the funnel opening (m)', 1e-4, 1.0)
    fruit_radius_max: float = _p('r_f_max, largest fruit radius (m)', 1e-4, 1.0)

    def __post_init__(self) -> None:
        _check('gripper', self)


@dataclass(frozen=True)
class ProMPParams:
    """The two-phase ProMP: MP1 (reach) over [0, t1), MP2 (push and pick) over [t1, T]."""

    duration: float = _p('T, duration of the demonstrations (s)', 1e-3, 100.0)
    switch_time: float = _p('t1, time where MP1 hands over to MP2 at p_bs (s)', 0.0, 100.0)
    mp1_n_basis: int = _p('Basis functions of MP1', 2, 50)
    mp1_width: float = _p('Width h of the MP1 Gaussian basis (phase^2)', 1e-6, 10.0)
    mp2_n_basis: int = _p('Basis functions of MP2', 2, 50)
    mp2_width: float = _p('Width h of the MP2 Gaussian basis (phase^2)', 1e-6, 10.0)
    mp2_grow_basis: bool = _p('Give MP2 at least one basis function per via-point', choices=(True, False))
    regularisation: float = _p('lambda of Eq. (3)', 0.0, 1.0)
    weight_prior_variance: float = _p('Added to the diagonal of the learnt Sigma_w (m^2)', 0.0, 1.0)
    n_steps: int = _p('Samples of the planned path over [0, T]', 10, 100000)
    desired_variance: float = _p('Sigma_x* at start, p_bs, below-target and target (m^2)', 1e-14, 1.0)
    push_variance: float = _p('Sigma_x* at the pushing via-points (m^2)', 1e-14, 1.0)
    approach_offset: float = _p('p_bs = p_ts - [0, 0, offset] (m)', 1e-3, 1.0)
    below_target_margin: float = _p('Extra clearance of the below-target point (m)', 0.0, 0.1)

    def __post_init__(self) -> None:
        for name in ('mp1_n_basis', 'mp2_n_basis', 'n_steps'):
            value = getattr(self, name)
            if isinstance(value, bool) or not float(value).is_integer():
                raise ParameterError(f'promp.{name} must be an integer, got {value!r}')
            object.__setattr__(self, name, int(value))
        _check('promp', self)
        if not 0.0 < self.switch_time < self.duration:
            raise ParameterError(f'promp.switch_time t1 = {self.switch_time} must lie in (0, T) with '
                                 f'T = promp.duration = {self.duration}')


@dataclass(frozen=True)
class DemoParams:
    """Synthetic demonstrations (Sect. III): nominal paths and their noisy samples."""

    n_nominal: int = _p('Nominal paths, one per end point', 1, 1000)
    n_samples: int = _p('Noisy samples of each nominal path', 1, 1000)
    end_std: float = _p('Std of a sample end point about its nominal end (m)', 0.0, 1.0)
    radius: float = _p('Distance of the nominal end points from the goal (m)', 1e-4, 1.0)
    layout: str = _p('End points on a sphere or on the paper\'s horizontal circle',
                     choices=('sphere', 'circle'))
    seed: int = _p('Seed of the end-point noise', 0, 2**31 - 1)

    def __post_init__(self) -> None:
        _check('demos', self)


@dataclass(frozen=True)
class SIPParams:
    """Stochastically-driven Interactive Planner (Algorithm 1)."""

    pushing: bool = _p('Plan pushes (false: condition only at start, p_bs and target)',
                       choices=(True, False))
    cluster_radius: float = _p('r of the radius nearest neighbours search (m)', 1e-4, 10.0)
    level_tolerance: float = _p('|dz| below which two fruits are at quasi-equal level (m)', 0.0, 1.0)
    push_overlap: float = _p('How far the gripper rim presses into a pushed fruit (m, paper: 0)', 0.0, 0.03)
    signed_inclination: bool = _p('theta_0 negative for a stem leaning against u_p (paper: unsigned)',
                                  choices=(True, False))
    strategy: str = _p('Which fruits to push, where and how far: geometric (those in the funnel\'s '
                       'swept volume, docs/reading.md) or paper (Algorithm 1 as printed)',
                       choices=('geometric', 'paper'))
    occlusion_margin: float = _p('geometric: a fruit whose centre comes within r_g_max plus this of the '
                                 'funnel\'s axis is in its way (m)', -0.02, 0.05)
    clearance_margin: float = _p('geometric: a pushed fruit clears the funnel\'s column by this (m)',
                                 0.0, 0.05)
    max_swing: float = _p('geometric: largest swing of a pushed stem (rad)', 0.02, 1.5)
    passages: bool = _p('geometric: rise through a gap in a level of fruits in the way when there is '
                        'one, instead of pushing them', choices=(True, False))
    passage_margin: float = _p('geometric: a passage keeps fruits this far clear of the rim (m)', -0.03, 0.05)

    def __post_init__(self) -> None:
        _check('sip', self)


@dataclass(frozen=True)
class TimingParams:
    """How the planned joint path is timed (docs/reading.md, "Timing")."""

    mode: str = _p('optimal: as fast as the joint limits and the speed caps allow (TOPP-RA on the '
                   'path); uniform: the paper\'s per-phase stretch of the nominal timing',
                   choices=('optimal', 'uniform'))
    push_speed_max: float = _p('optimal: largest gripper speed from p_bs to the target, through the '
                               'pushes (m/s)', 0.01, 10.0)
    target_speed_max: float = _p('optimal: largest gripper speed on reaching the target (m/s, 0: at rest)',
                                 0.0, 10.0)
    junction_refinement: int = _p('optimal: grid steps of the timing in each of the last two sample '
                                  'intervals before p_bs, where MP1 meets MP2 at an angle', 1, 64)

    def __post_init__(self) -> None:
        value = self.junction_refinement
        if isinstance(value, bool) or not float(value).is_integer():
            raise ParameterError(f'timing.junction_refinement must be an integer, got {value!r}')
        object.__setattr__(self, 'junction_refinement', int(value))
        _check('timing', self)


@dataclass(frozen=True)
class ClosedLoopParams:
    """Re-planning while a pick executes (:mod:`iprompt_ros.closed_loop`; the paper's future work)."""

    enabled: bool = _p('Re-plan from the arm\'s state when detections show a fruit back in the funnel\'s '
                       'way or the target moved', choices=(True, False))
    max_replans: int = _p('Most re-plans in one pick', 0, 10)
    period: float = _p('Time between two detections that are checked (s)', 1e-3, 1.0)
    target_tolerance: float = _p('The target moved more than this from where the plan aims: re-plan (m)',
                                 1e-4, 0.1)
    fruit_tolerance: float = _p('A fruit still to be pushed moved more than this from where the plan '
                                'meets it, or a fruit in the way moved this far from where the plan '
                                'left it: re-plan (m)', 1e-4, 0.1)
    intrusion_margin: float = _p('A fruit is in the way when the rest of the path rises past its centre '
                                 'within r_g_max plus this (m)', -0.02, 0.05)
    freeze_distance: float = _p('No re-plan once the opening is within this below the target\'s '
                                'centre: the target is entering (m)', 0.0, 0.2)
    replan: str = _p('rest: MP2 re-conditioned from the arm\'s position; fresh: a whole new plan from it',
                     choices=('rest', 'fresh'))

    def __post_init__(self) -> None:
        value = self.max_replans
        if isinstance(value, bool) or not float(value).is_integer():
            raise ParameterError(f'closed_loop.max_replans must be an integer, got {value!r}')
        object.__setattr__(self, 'max_replans', int(value))
        _check('closed_loop', self)


GROUPS: dict[str, type] = {'arm': ArmParams, 'gripper': GripperParams, 'promp': ProMPParams,
                           'demos': DemoParams, 'sip': SIPParams, 'timing': TimingParams,
                           'closed_loop': ClosedLoopParams}


@dataclass(frozen=True)
class PlannerParams:
    """Every parameter of the planner, grouped as in ``config/planner.yaml``."""

    arm: ArmParams
    gripper: GripperParams
    promp: ProMPParams
    demos: DemoParams
    sip: SIPParams
    timing: TimingParams
    closed_loop: ClosedLoopParams
    frame_id: str = 'arm_base'

    @classmethod
    def default(cls) -> 'PlannerParams':
        """The parameters of the bundled ``config/planner.yaml``."""
        return cls.from_yaml(config_path('planner.yaml'))

    @classmethod
    def from_yaml(cls, path: str | Path, node_name: str = 'planner_node') -> 'PlannerParams':
        """Read a ROS 2 parameter file (``/**`` and ``node_name`` sections, later ones win)."""
        return cls.from_flat(load_parameter_file(path, node_name))

    @classmethod
    def from_flat(cls, flat: Mapping[str, Any], base: 'PlannerParams | None' = None) -> 'PlannerParams':
        """Build from dotted names; names missing from ``flat`` come from ``base``."""
        groups = build_groups(GROUPS, flat, base, extra={'frame_id'})
        frame_id = flat.get('frame_id', base.frame_id if base is not None else 'arm_base')
        if not isinstance(frame_id, str) or not frame_id:
            raise ParameterError(f'frame_id must be a non-empty string, got {frame_id!r}')
        return cls(frame_id=frame_id, **groups)

    def to_flat(self) -> dict[str, Any]:
        """Dotted name -> value, lists for vectors (as ROS parameters hold them)."""
        return {'frame_id': self.frame_id, **flatten_groups(self, GROUPS)}

    def replace(self, **flat: Any) -> 'PlannerParams':
        """A copy with some dotted parameters changed, e.g. ``replace(**{'sip.pushing': False})``."""
        return PlannerParams.from_flat(flat, base=self)


def build_groups(groups: Mapping[str, type], flat: Mapping[str, Any], base: Any = None,
                 extra: set[str] = frozenset(), what: str = 'parameter') -> dict[str, Any]:
    """The group dataclasses of ``groups`` (name -> class) from dotted names ``group.field``.

    Names missing from ``flat`` come from ``base`` (an object with one attribute per group); names
    neither declared nor in ``extra`` are refused, and so is a field missing from both.
    """
    known = {f'{group}.{f.name}' for group, kind in groups.items() for f in dataclasses.fields(kind)} | set(extra)
    unknown = sorted(set(flat) - known)
    if unknown:
        raise ParameterError(f'unknown {what}(s): {", ".join(unknown)}')
    built = {}
    for group, kind in groups.items():
        values = {}
        for f in dataclasses.fields(kind):
            name = f'{group}.{f.name}'
            if name in flat:
                values[f.name] = flat[name]
            elif base is not None:
                values[f.name] = getattr(getattr(base, group), f.name)
            else:
                raise ParameterError(f'{what} {name} is missing')
        try:
            built[group] = kind(**values)
        except TypeError as exc:
            raise ParameterError(f'{group}: {exc}') from exc
    return built


def flatten_groups(obj: Any, groups: Mapping[str, type]) -> dict[str, Any]:
    """Dotted name -> value of every group field of ``obj``, lists for vectors (as ROS holds them)."""
    flat: dict[str, Any] = {}
    for group in groups:
        part = getattr(obj, group)
        for f in dataclasses.fields(part):
            value = getattr(part, f.name)
            flat[f'{group}.{f.name}'] = list(value) if isinstance(value, tuple) else value
    return flat


def describe(name: str) -> dict[str, Any]:
    """Description, range and choices of a dotted parameter name, for ROS parameter descriptors."""
    if name == 'frame_id':
        return {'description': 'Frame of the detections and the plan', 'low': None, 'high': None,
                'choices': None}
    group, _, field_name = name.partition('.')
    for f in dataclasses.fields(GROUPS[group]):
        if f.name == field_name:
            return dict(f.metadata)
    raise ParameterError(f'unknown parameter {name}')


def _flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(_flatten(value, f'{name}.'))
        else:
            flat[name] = value
    return flat


def load_parameter_file(path: str | Path, node_name: str = 'planner_node') -> dict[str, Any]:
    """Read a ROS 2 parameter file into dotted name -> value for one node.

    Sections ``/**``, ``node_name`` and ``/node_name`` apply, in that order.
    """
    path = Path(path)
    try:
        tree = load_yaml_file(path)     # a regular file, bounded in size, depth and aliases
    except YamlLimitError as exc:
        raise ParameterError(f'cannot read parameter file {exc}') from None
    if not isinstance(tree, Mapping):
        raise ParameterError(f'parameter file {path} does not hold a mapping of node names')
    flat: dict[str, Any] = {}
    for section in ('/**', node_name, f'/{node_name}'):
        entry = tree.get(section)
        if entry is None:
            continue
        if not isinstance(entry, Mapping) or 'ros__parameters' not in entry:
            raise ParameterError(f'{path}: section {section!r} has no ros__parameters')
        flat.update(_flatten(entry['ros__parameters']))
    return flat
