"""The link frames of a URDF: each joint's transform from its parent link to its child.

The transform is taken at a joint position.

What robot_state_publisher computes from ``/robot_description`` and ``joint_states``, for the one
robot this package describes (:mod:`iprompt_ros.sim.urdf`): a tree of fixed, prismatic, revolute
and continuous joints, each with an origin (xyz, rpy) and an axis. harvester_sim_node publishes the
result on ``/tf`` and ``/tf_static`` (:mod:`iprompt_ros.ros.robot_model`), so RViz and Foxglove
draw the arm where the simulation has it.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass

import numpy as np

MOVING = ('prismatic', 'revolute', 'continuous')


class UrdfError(ValueError):
    """A URDF text this module cannot read; the message says what is wrong."""


def _quaternion_from_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """[x, y, z, w] of a rotation by ``angle`` (rad) about the unit vector ``axis``."""
    half = 0.5 * angle
    return np.append(np.sin(half) * axis, math.cos(half))


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the rotation ``a`` then (in a's frame) ``b``, quaternions [x, y, z, w]."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Return the vector ``v`` (3,) rotated by the unit quaternion ``q`` [x, y, z, w]."""
    u, w = np.asarray(q[:3]), float(q[3])
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def quaternion_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Map URDF's rpy (fixed axes: roll about x, pitch about y, yaw about z) to [x, y, z, w]."""
    qx = _quaternion_from_axis_angle(np.array([1.0, 0.0, 0.0]), roll)
    qy = _quaternion_from_axis_angle(np.array([0.0, 1.0, 0.0]), pitch)
    qz = _quaternion_from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
    return quaternion_multiply(qz, quaternion_multiply(qy, qx))


@dataclass(frozen=True)
class UrdfJoint:
    """One joint: ``child`` link frame in ``parent``'s, at origin ``xyz`` (m) and ``rpy`` (rad).

    It moves along / about the unit ``axis`` (in the joint frame) for prismatic / revolute joints.
    """

    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]

    @property
    def moving(self) -> bool:
        return self.kind in MOVING

    def transform(self, position: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Return translation (3,) and rotation [x, y, z, w] of the child frame in the parent's.

        They are taken at the joint position ``position`` (m or rad; ignored for fixed joints).
        """
        translation = np.array(self.xyz, dtype=float)
        rotation = quaternion_from_rpy(*self.rpy)
        axis = np.array(self.axis, dtype=float)
        if self.kind == 'prismatic':
            translation = translation + rotate(rotation, axis * position)
        elif self.kind in ('revolute', 'continuous'):
            rotation = quaternion_multiply(rotation, _quaternion_from_axis_angle(axis, position))
        return translation, rotation


def _triple(
    text: str | None, default: tuple[float, float, float], what: str
) -> tuple[float, float, float]:
    if text is None:
        return default
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise UrdfError(f'{what}: {text!r} is not three finite numbers')
    return values  # type: ignore[return-value]


def urdf_joints(text: str) -> list[UrdfJoint]:
    """Every joint of a URDF text, in document order.

    Raises
    ------
    UrdfError
        Not XML, not a ``<robot>``, a joint without name, type, parent or child, an unsupported
        joint type (floating, planar), or a malformed origin or axis.
    """
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        raise UrdfError(f'not a URDF: {exc}') from None
    if root.tag != 'robot':
        raise UrdfError(f'not a URDF: the root element is <{root.tag}>, not <robot>')
    joints = []
    for element in root.iter('joint'):
        name, kind = element.get('name'), element.get('type')
        parent, child = element.find('parent'), element.find('child')
        if (
            not name
            or not kind
            or parent is None
            or child is None
            or not parent.get('link')
            or not child.get('link')
        ):
            raise UrdfError(
                f'joint {name!r}: needs a name, a type, a parent link and a child link'
            )
        if kind not in ('fixed', *MOVING):
            raise UrdfError(
                f'joint {name!r}: type {kind!r} is not supported (fixed, {", ".join(MOVING)})'
            )
        origin = element.find('origin')
        axis_element = element.find('axis')
        axis = _triple(
            axis_element.get('xyz') if axis_element is not None else None,
            (1.0, 0.0, 0.0),
            f'joint {name!r} axis',
        )
        norm = math.sqrt(sum(a * a for a in axis))
        if kind in MOVING and norm == 0:
            raise UrdfError(f'joint {name!r}: its axis is zero')
        joints.append(
            UrdfJoint(
                name=name,
                kind=kind,
                parent=parent.get('link'),
                child=child.get('link'),
                xyz=_triple(
                    origin.get('xyz') if origin is not None else None,
                    (0.0, 0.0, 0.0),
                    f'joint {name!r} xyz',
                ),
                rpy=_triple(
                    origin.get('rpy') if origin is not None else None,
                    (0.0, 0.0, 0.0),
                    f'joint {name!r} rpy',
                ),
                axis=tuple(a / norm for a in axis) if norm else axis,
            )
        )  # type: ignore[arg-type]
    return joints


def chain_transform(
    joints: list[UrdfJoint], positions: dict[str, float], base: str, link: str
) -> tuple[np.ndarray, np.ndarray]:
    """Return translation and rotation of ``link``'s frame in ``base``'s, an ancestor of it.

    The joints are at ``positions`` (joint name -> position; missing moving joints at 0).
    """
    by_child = {j.child: j for j in joints}
    path = []
    frame = link
    while frame != base:
        joint = by_child.get(frame)
        if joint is None:
            raise UrdfError(f'{base!r} is not an ancestor of {link!r}')
        path.append(joint)
        frame = joint.parent
    translation, rotation = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
    for joint in reversed(path):
        t, r = joint.transform(positions.get(joint.name, 0.0))
        translation = translation + rotate(rotation, t)
        rotation = quaternion_multiply(rotation, r)
    return translation, rotation
