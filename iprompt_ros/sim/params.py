"""Simulation parameters: typed, range-checked, read from ``config/harvester_sim.yaml``.

The arm's geometry, joint limits and the gripper's radii are *not* here: they are facts of
``config/planner.yaml`` (:class:`iprompt_ros.params.PlannerParams`) and the simulation reads them from
there. This file holds only what the simulation adds: physics, controller gains and effort limits, stem and
fruit bodies, the funnel's shape and its infra-red sensors, the mobile base and the polytunnel.

Dotted names as for the planner: the field ``time_step`` of group ``physics`` is the ROS parameter
``physics.time_step`` of the ``harvester_sim_node``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from iprompt_ros.errors import ParameterError
from iprompt_ros.params import build_groups, check_value, flatten_groups, load_parameter_file
from iprompt_ros.resources import config_path

NODE_NAME = 'harvester_sim_node'


def _p(description: str, low: float | None = None, high: float | None = None,
       choices: tuple[Any, ...] | None = None, length: int | None = None) -> Any:
    """Declare a field: description, closed range [low, high] (every element), choices, vector length."""
    return field(metadata={'description': description, 'low': low, 'high': high, 'choices': choices,
                           'length': length})


def _validate(group: str, obj: Any) -> None:
    """Coerce integers and vectors (to tuples of float), then check every field of ``obj`` against its
    declaration."""
    for f in dataclasses.fields(obj):
        meta, name, value = f.metadata, f'{group}.{f.name}', getattr(obj, f.name)
        if meta.get('choices') is None and f.type in ('int', int):
            if isinstance(value, bool) or not float(value).is_integer():
                raise ParameterError(f'{name} must be an integer, got {value!r}')
            value = int(value)
        elif meta.get('choices') is None and f.type in ('float', float):
            try:
                value = float(value)
            except (TypeError, ValueError) as exc:
                raise ParameterError(f'{name} must be a number, got {value!r}') from exc
        elif meta.get('choices') is None and meta.get('length') is not None:
            try:
                array = np.asarray(value, dtype=float).reshape(-1)
            except (TypeError, ValueError) as exc:
                raise ParameterError(f'{name} must be a list of numbers, got {value!r}') from exc
            length = meta['length']
            if length > 0 and array.size != length:
                raise ParameterError(f'{name} must have {length} elements, got {array.size}')
            if length == 0 and array.size == 0:
                raise ParameterError(f'{name} must not be empty')
            value = tuple(float(v) for v in array)
        check_value(name, value, meta)
        object.__setattr__(obj, f.name, value)


@dataclass(frozen=True)
class PhysicsParams:
    """The pybullet world."""

    time_step: float = _p('Physics step (s); the controller and the sensors run every step', 1e-5, 0.05)
    solver_iterations: int = _p('Constraint solver iterations per step', 1, 1000)
    gravity: float = _p('Gravitational acceleration, along -k (m/s^2)', 0.0, 100.0)

    def __post_init__(self) -> None:
        _validate('physics', self)


@dataclass(frozen=True)
class ControllerParams:
    """Computed-torque effort controller of the three arm joints (z, shoulder, elbow)."""

    kp: tuple[float, float, float] = _p('Position gains (1/s^2): omega^2 of the error dynamics', 0.0,
                                        1e6, length=3)
    kd: tuple[float, float, float] = _p('Velocity gains (1/s): 2 zeta omega', 0.0, 1e4, length=3)
    effort_max: tuple[float, float, float] = _p('Effort limits (N, N m, N m); also the URDF limits',
                                                1e-6, 1e5, length=3)
    table_clearance: float = _p('Goals whose reference brings the arm closer than this to a table top are '
                                'refused (m); covers the tracking error', 0.0, 0.1)
    reference_effort: float = _p('Goals whose reference alone needs more than this fraction of effort_max are '
                                 'refused; the rest is kept for tracking', 0.01, 1.0)

    def __post_init__(self) -> None:
        _validate('controller', self)

    def tracking_overshoot(self, velocity_max) -> np.ndarray:
        """How far (m, rad, rad) the arm overshoots a reference that stops dead at ``velocity_max (3,)``: the
        error obeys e'' + kd e' + kp e = 0 (critically damped, omega = sqrt(kp)), whose peak is
        v / (e omega). Shape (3,); 0 for a joint without gain."""
        kp = np.asarray(self.kp, dtype=float)
        with np.errstate(divide='ignore'):
            return np.where(kp > 0, np.asarray(velocity_max, dtype=float) / (math.e * np.sqrt(kp)), 0.0)


@dataclass(frozen=True)
class StemParams:
    """Stems: rigid capsules hinged at the root on three axes, with spring-damper torques."""

    radius: float = _p('Stem radius (m)', 1e-4, 0.05)
    mass: float = _p('Stem mass (kg)', 1e-6, 1.0)
    default_stiffness: float = _p('Hinge stiffness k where the scene gives none (N m/rad)', 1e-6, 1e4)
    default_damping: float = _p('Hinge damping d (N m s/rad)', 0.0, 1e3)
    gravity_preload: bool = _p('Preload the hinge with the gravity torque at rest, so the scene pose is '
                               'the equilibrium (false: inclined stems sag under gravity)',
                               choices=(True, False))
    stability_bound: float = _p('Largest sqrt(k/I) dt (and d dt / I) allowed; explicit springs diverge '
                                'above 2', 0.01, 2.0)
    buckling: bool = _p('Let the stem shorten (buckle) along its axis when a fruit is pushed towards its '
                        'root (false: rigid in length)', choices=(True, False))
    compression_stiffness: float = _p('Spring against buckling (N/m)', 0.0, 1e5)
    axial_damping: float = _p('Damping of the buckling (N s/m)', 0.0, 1e3)
    max_compression: float = _p('Largest buckling (m)', 0.0, 1.0)

    def __post_init__(self) -> None:
        _validate('stem', self)


@dataclass(frozen=True)
class FruitParams:
    """Fruit bodies: spheres on the stems' ends."""

    radius: float = _p('Fruit radius (m); at most gripper.fruit_radius_max of planner.yaml', 1e-3, 0.1)
    mass: float = _p('Fruit mass (kg)', 1e-4, 1.0)
    friction: float = _p('Lateral friction coefficient of fruits and stems', 0.0, 10.0)

    def __post_init__(self) -> None:
        _validate('fruit', self)


@dataclass(frozen=True)
class FunnelParams:
    """The funnel gripper: shape, infra-red sensors and the cut.

    The opening radius is ``gripper.opening_radius`` (r_g_max) of planner.yaml; the gripper frame is the
    centre of the opening, the funnel hangs below it.
    """

    height: float = _p('Depth of the funnel below its opening (m)', 1e-3, 0.5)
    bottom_radius: float = _p('Inner radius at the funnel bottom (m)', 0.0, 0.5)
    segments: int = _p('Flat plates (fingers) approximating the cone', 3, 64)
    wall_thickness: float = _p('Plate thickness (m)', 1e-4, 0.05)
    mass: float = _p('Gripper mass (kg)', 1e-3, 10.0)
    ir_depth: float = _p('Depth of the infra-red beams below the opening (m)', 0.0, 0.5)
    ir_angles: tuple[float, ...] = _p('Azimuth of each beam across the funnel, gripper frame (rad)',
                                      -10.0, 10.0, length=0)
    ir_inset: float = _p('Beams start this far inside the funnel wall (m)', 0.0, 0.05)
    ir_min_beams: int = _p('Beams a fruit must block to count as inside', 1, 64)
    cut_lift: float = _p('Rise of the arm on detecting the target, before the cut (m)', 0.0, 0.2)
    lift_duration: float = _p('Time of the cut lift (s)', 1e-3, 10.0)
    cut_delay: float = _p('Scissor time after the lift, before the fruit counts as cut (s)', 0.0, 10.0)
    detect_timeout: float = _p('After the trajectory ends, how long to wait for the target (s)', 0.0,
                               60.0)

    def __post_init__(self) -> None:
        _validate('funnel', self)
        if self.ir_min_beams > len(self.ir_angles):
            raise ParameterError(f'funnel.ir_min_beams = {self.ir_min_beams} exceeds the '
                                 f'{len(self.ir_angles)} beams of funnel.ir_angles')
        if self.ir_depth > self.height:
            raise ParameterError(f'funnel.ir_depth = {self.ir_depth} is below the funnel bottom '
                                 f'(funnel.height = {self.height})')


@dataclass(frozen=True)
class RobotParams:
    """The Thorvald-like mobile base (static here) and the arm's bodies."""

    arm_base_height: float = _p('Arm base frame above the ground (m)', 0.05, 5.0)
    link_drop: float = _p('Arm links run this far below the gripper frame (m)', 0.0, 1.0)
    link_width: float = _p('Width of the arm links (m)', 1e-3, 0.5)
    link_thickness: float = _p('Thickness of the arm links (m)', 1e-3, 0.5)
    carriage_mass: float = _p('Mass moved by the z joint only (kg)', 1e-3, 100.0)
    link1_mass: float = _p('Mass of link 1 (kg)', 1e-3, 100.0)
    link2_mass: float = _p('Mass of link 2 (kg)', 1e-3, 100.0)
    chassis_size: tuple[float, float, float] = _p('Chassis box (m)', 0.01, 10.0, length=3)
    wheel_radius: float = _p('Wheel radius (m)', 0.01, 2.0)
    punnet_position: tuple[float, float, float] = _p('Centre of the punnet floor, arm base frame (m)',
                                                     -10.0, 10.0, length=3)
    punnet_size: tuple[float, float, float] = _p('Punnet inside length, width, wall height (m)', 0.01,
                                                 2.0, length=3)

    def __post_init__(self) -> None:
        _validate('robot', self)


@dataclass(frozen=True)
class TunnelParams:
    """Polytunnel: two parallel table tops along i, one each side of the robot."""

    table_near_y: float = _p('|y| of the table edge nearest the robot (m)', 0.0, 10.0)
    table_width: float = _p('Table-top width across the row (m)', 0.01, 10.0)
    table_thickness: float = _p('Table-top thickness, above the table-top plane (m)', 1e-3, 1.0)
    row_length: float = _p('Length of the tables along i (m)', 0.1, 200.0)
    hoop_spacing: float = _p('Distance between the tunnel hoops (m, visual only)', 0.1, 100.0)
    tunnel_height: float = _p('Height of the hoops above the table-top plane (m, visual only)', 0.1,
                              20.0)

    def __post_init__(self) -> None:
        _validate('tunnel', self)


@dataclass(frozen=True)
class MetricsParams:
    """Table I (iprompt_ros.sim.metrics)."""

    altitude_tolerance: float = _p('Gripper at a fruit\'s altitude when |dz| <= this (m)', 0.0, 0.1)
    log_max_duration: float = _p('The per-step log (cleared at each pick) stops after this long (s)',
                                 0.0, 1e5)

    def __post_init__(self) -> None:
        _validate('metrics', self)


GROUPS: dict[str, type] = {'physics': PhysicsParams, 'controller': ControllerParams, 'stem': StemParams,
                           'fruit': FruitParams, 'funnel': FunnelParams, 'robot': RobotParams,
                           'tunnel': TunnelParams, 'metrics': MetricsParams}

#: Node-level parameters (no group), with their type and description.
TOP_LEVEL: dict[str, tuple[type, str]] = {
    'gui': (bool, 'Open the pybullet GUI instead of running headless (DIRECT)'),
    'scene': (str, 'Scene to load at start: a name under config/scenes or a path; empty for none'),
    'real_time_factor': (float, 'Simulated seconds per wall second the node aims at; 0 = as fast as '
                                'possible'),
}


@dataclass(frozen=True)
class SimParams:
    """Every simulation parameter, grouped as in ``config/harvester_sim.yaml``."""

    physics: PhysicsParams
    controller: ControllerParams
    stem: StemParams
    fruit: FruitParams
    funnel: FunnelParams
    robot: RobotParams
    tunnel: TunnelParams
    metrics: MetricsParams
    gui: bool = False
    scene: str = ''
    real_time_factor: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.gui, bool):
            raise ParameterError(f'gui must be true or false, got {self.gui!r}')
        if not isinstance(self.scene, str):
            raise ParameterError(f'scene must be a string, got {self.scene!r}')
        if not (isinstance(self.real_time_factor, (int, float)) and math.isfinite(self.real_time_factor)
                and self.real_time_factor >= 0):
            raise ParameterError(f'real_time_factor must be >= 0, got {self.real_time_factor!r}')

    @classmethod
    def default(cls) -> 'SimParams':
        """Read the bundled ``config/harvester_sim.yaml``."""
        return cls.from_yaml(config_path('harvester_sim.yaml'))

    @classmethod
    def from_yaml(cls, path: str | Path, node_name: str = NODE_NAME) -> 'SimParams':
        """Read a ROS 2 parameter file (``/**`` then ``node_name`` sections, later ones win)."""
        return cls.from_flat(load_parameter_file(path, node_name))

    @classmethod
    def from_flat(cls, flat: Mapping[str, Any], base: 'SimParams | None' = None) -> 'SimParams':
        """Build from dotted names; names missing from ``flat`` come from ``base``."""
        groups = build_groups(GROUPS, flat, base, extra=set(TOP_LEVEL), what='simulation parameter')
        top = {name: flat.get(name, getattr(base, name) if base is not None else None)
               for name in TOP_LEVEL}
        top = {name: value for name, value in top.items() if value is not None}
        if 'real_time_factor' in top and not isinstance(top['real_time_factor'], bool):
            top['real_time_factor'] = float(top['real_time_factor'])
        return cls(**groups, **top)

    def to_flat(self) -> dict[str, Any]:
        """Dotted name -> value, lists for vectors (as ROS parameters hold them)."""
        return {**{name: getattr(self, name) for name in TOP_LEVEL}, **flatten_groups(self, GROUPS)}

    def replace(self, **flat: Any) -> 'SimParams':
        """Copy with some dotted parameters changed.

        Example: ``params.replace(**{'physics.time_step': 1e-3})``.
        """
        return SimParams.from_flat(flat, base=self)


def describe(name: str) -> dict[str, Any]:
    """Return description, range and choices of a dotted simulation parameter (ROS descriptors)."""
    if name in TOP_LEVEL:
        return {'description': TOP_LEVEL[name][1], 'low': None, 'high': None, 'choices': None,
                'length': None}
    group, _, field_name = name.partition('.')
    if group in GROUPS:
        for f in dataclasses.fields(GROUPS[group]):
            if f.name == field_name:
                return dict(f.metadata)
    raise ParameterError(f'unknown simulation parameter {name}')
