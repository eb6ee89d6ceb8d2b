"""The scene's strawberries in pybullet: a stem and a fruit, hinged at the stem root on three axes.

Each fruit is one fixed-base multibody: the base sits at the stem root (on the table-top plane),
rotated so that its local -z axis points from the root to the fruit; three co-located revolute
joints about the base's x, y (bending) and z (twist about the stem), then a joint along the stem
carry the stem capsule, and a fixed joint the fruit sphere at the stem's end. A spring-damper
``preload - k r - d w`` on each joint, applied every step, pulls the fruit back to the scene pose,
so a pushed fruit swings back. ``preload`` is the gravity load at the rest pose
(``stem.gravity_preload``), so an inclined "stiff" stem stays where the scene put it instead of
sagging by m g L sin(theta_0) / k.

The joint along the stem (``stem.buckling``) lets a fruit pushed from below rise as a real stem
buckles, against ``stem.compression_stiffness``, up to ``stem.max_compression``; it never stretches
(a joint limit at zero). With ``stem.buckling`` false it is fixed: the stem is rigid in length, and
a funnel rim meeting a fruit's underside is met by the full reaction of a rigid rod.

Explicit springs diverge when sqrt(k/I) dt > 2 (I the joint's effective inertia): a bending or
buckling stiffness that violates ``stem.stability_bound`` is refused; the twist axis, whose inertia
is that of the fruit about its own centre (tiny), gets its stiffness and damping reduced to the
bound instead, as the twist of a sphere on a stem does not matter to the pick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from iprompt_ros.errors import SceneError
from iprompt_ros.planning.scene import Scene
from iprompt_ros.sim.geometry import rotation_to
from iprompt_ros.sim.params import FruitParams, StemParams

#: Joint (and link) indices inside a fruit multibody: hinge (bend x, bend y, twist), slide along
#: the stem.
HINGE_JOINTS = (0, 1, 2)
SLIDE_JOINT = 3
STEM_LINK = 3
FRUIT_LINK = 4
_CUT = (math.nan, math.nan, math.nan)  # position row of a fruit that has been cut
_HINGE_MASS = 1e-4  # the hinge links without shape: their mass only keeps the tree well formed


@dataclass(frozen=True)
class Hinge:
    """The springs of one stem: bend x, bend y, twist and, if buckling, the slide.

    The arrays have shape (m,), one entry per spring.

    Attributes
    ----------
    stiffness, damping : array
        k (N m/rad; N/m for the slide) and d (N m s/rad; N s/m) per joint, after the twist clamp.
    preload : array
        Load at rest (N m; N): the gravity load at the scene pose, or zero.
    inertia : array
        Diagonal of the mass matrix at rest (kg m^2; kg), for the stability bound.
    """

    stiffness: np.ndarray
    damping: np.ndarray
    preload: np.ndarray
    inertia: np.ndarray


class FruitShapes:
    """The collision and visual shapes of fruits and stems in one pybullet client, each made once.

    pybullet frees no shape until ``resetSimulation``, even when the bodies that used it are
    removed: one sphere serves every fruit, and a stem capsule every stem (and cut stub) of its
    length.
    """

    RIPE_RGBA = (0.85, 0.05, 0.05, 1.0)
    UNRIPE_RGBA = (0.2, 0.7, 0.2, 1.0)
    STEM_RGBA = (0.3, 0.5, 0.2, 1.0)

    def __init__(self, client: int, stem: StemParams, fruit: FruitParams) -> None:
        self.client = client
        self.stem_radius = stem.radius
        c, r = client, fruit.radius
        self.fruit_collision = p.createCollisionShape(p.GEOM_SPHERE, radius=r, physicsClientId=c)
        self._fruit_visual = {
            True: p.createVisualShape(
                p.GEOM_SPHERE, radius=r, rgbaColor=self.RIPE_RGBA, physicsClientId=c
            ),
            False: p.createVisualShape(
                p.GEOM_SPHERE, radius=r, rgbaColor=self.UNRIPE_RGBA, physicsClientId=c
            ),
        }
        self._stems: dict[float, tuple[int, int]] = {}

    def fruit_visual(self, ripe: bool) -> int:
        return self._fruit_visual[bool(ripe)]

    def stem(self, cylinder: float) -> tuple[int, int]:
        """Collision and visual capsule whose cylinder (caps excluded) is ``cylinder`` m long."""
        key = round(float(cylinder), 9)
        if key not in self._stems:
            c = self.client
            self._stems[key] = (
                p.createCollisionShape(
                    p.GEOM_CAPSULE, radius=self.stem_radius, height=cylinder, physicsClientId=c
                ),
                p.createVisualShape(
                    p.GEOM_CAPSULE,
                    radius=self.stem_radius,
                    length=cylinder,
                    rgbaColor=self.STEM_RGBA,
                    physicsClientId=c,
                ),
            )
        return self._stems[key]


class HangingFruits:
    """Every fruit of a scene as a hinged stem-fruit body; springs, positions and cutting.

    Parameters
    ----------
    client : int
        pybullet physics client id.
    scene : Scene
    stem, fruit : StemParams, FruitParams
    time_step : float
        Physics step (s), for the stability bound.
    shapes : FruitShapes, optional
        The client's shapes (default: made here, for this scene alone).
    """

    def __init__(self, client: int, scene: Scene, stem: StemParams, fruit: FruitParams,
                 time_step: float, shapes: FruitShapes | None = None) -> None:
        self.client = client
        self.scene = scene
        self.ids: tuple[str, ...] = scene.ids
        self.rest_positions = np.array(scene.positions, dtype=float)
        self._stem, self._fruit, self._dt = stem, fruit, time_step
        self.bodies: list[int | None] = []
        self.hinges: list[Hinge] = []
        self._by_body: dict[int, int] = {}
        self._joints = HINGE_JOINTS + ((SLIDE_JOINT,) if stem.buckling else ())
        self.shapes = shapes or FruitShapes(client, stem, fruit)
        try:
            for i in range(len(scene)):
                self._create(i)
        except Exception:
            self.remove()  # a refused scene leaves no body behind
            raise
        self.rest_overlaps = self._find_overlaps()
        self._ignore_overlaps()
        self._refresh_arrays()

    # -- construction -----------------------------------------------------------------------------
    def _create(self, i: int) -> None:
        c, scene = self.client, self.scene
        fruit_id = scene.ids[i]
        root, centre = scene.stem_roots[i], scene.positions[i]
        length = float(np.linalg.norm(centre - root))
        r_f, r_s = self._fruit.radius, self._stem.radius
        visible = length - r_f  # the stem ends on the fruit's surface
        if visible <= r_s:
            raise SceneError(
                f'fruit {fruit_id}: stem length {length:.4f} m is shorter than the fruit radius '
                f'{r_f} m plus the stem radius'
            )
        # A capsule's height excludes its two caps: with the caps it spans the root to the fruit's
        # surface.
        stem_col, stem_vis = self.shapes.stem(max(visible - 2 * r_s, 1e-4))
        stem_mid = [0.0, 0.0, -0.5 * visible]
        fruit_vis = self.shapes.fruit_visual(scene.ripe[i])
        identity = [0.0, 0.0, 0.0, 1.0]
        slide = p.JOINT_PRISMATIC if self._stem.buckling else p.JOINT_FIXED
        body = p.createMultiBody(
            baseMass=0.0,
            basePosition=root.tolist(),
            baseOrientation=rotation_to(root - centre).tolist(),
            linkMasses=[_HINGE_MASS] * 3 + [self._stem.mass, self._fruit.mass],
            linkCollisionShapeIndices=[-1, -1, -1, stem_col, self.shapes.fruit_collision],
            linkVisualShapeIndices=[-1, -1, -1, stem_vis, fruit_vis],
            linkPositions=[[0.0, 0.0, 0.0]] * 4 + [[0.0, 0.0, -length]],
            linkOrientations=[identity] * 5,
            linkInertialFramePositions=[[0.0, 0.0, 0.0]] * 3 + [stem_mid, [0.0, 0.0, 0.0]],
            linkInertialFrameOrientations=[identity] * 5,
            linkParentIndices=[0, 1, 2, 3, 4],
            linkJointTypes=[p.JOINT_REVOLUTE] * 3 + [slide, p.JOINT_FIXED],
            linkJointAxis=[
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
                [0.0, 0.0, 1.0],
                [0.0, 0.0, 0.0],
            ],
            physicsClientId=c,
        )
        joints = self._joints
        # The default velocity motors would hold the joints rigid; the springs are the only loads.
        p.setJointMotorControlArray(body, joints, p.VELOCITY_CONTROL, forces=[0.0] * len(joints),
                                    physicsClientId=c)
        if self._stem.buckling:  # the stem shortens (towards the root, +z) but never stretches
            p.changeDynamics(
                body,
                SLIDE_JOINT,
                jointLowerLimit=0.0,
                jointUpperLimit=self._stem.max_compression,
                physicsClientId=c,
            )
        # pybullet's default link damping (0.04) would add drag the parameters do not declare.
        p.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        for link in (STEM_LINK, FRUIT_LINK):
            p.changeDynamics(body, link, lateralFriction=self._fruit.friction, physicsClientId=c)
        try:
            hinge = self._hinge(i, body)
        except SceneError:
            p.removeBody(body, physicsClientId=c)
            raise
        if i < len(self.bodies):
            self.bodies[i], self.hinges[i] = body, hinge
        else:
            self.bodies.append(body)
            self.hinges.append(hinge)
        self._by_body[body] = i

    def _hinge(self, i: int, body: int) -> Hinge:
        c, fruit_id, stem = self.client, self.scene.ids[i], self._stem
        m = len(self._joints)
        inertia = np.diag(np.asarray(p.calculateMassMatrix(body, [0.0] * m, physicsClientId=c)))
        preload = self._gravity_hold(body)[:m] if stem.gravity_preload else np.zeros(m)
        k = float(self.scene.stiffness[i])
        k = stem.default_stiffness if math.isnan(k) else k
        stiffness = np.array([k, k, k, stem.compression_stiffness][:m])
        damping = np.array([stem.default_damping] * 3 + [stem.axial_damping])[:m]
        bound, dt = stem.stability_bound, self._dt
        k_max = (bound / dt) ** 2 * inertia  # sqrt(k / I) dt <= bound
        d_max = bound * inertia / dt  # d dt / I <= bound
        for j, what, unit in (
            (0, 'bending', 'N m/rad'),
            (1, 'bending', 'N m/rad'),
            (3, 'buckling', 'N/m'),
        ):
            if j >= m:
                continue
            if stiffness[j] > k_max[j]:
                raise SceneError(
                    f'fruit {fruit_id}: stem {what} stiffness {stiffness[j]} {unit} makes the '
                    f'explicit spring unstable at physics.time_step {dt} s (largest '
                    f'{k_max[j]:.4g}); reduce the time step or the stiffness'
                )
            if damping[j] > d_max[j]:
                raise SceneError(
                    f'fruit {fruit_id}: stem {what} damping {damping[j]} is unstable at '
                    f'physics.time_step {dt} s (largest {d_max[j]:.4g})'
                )
        return Hinge(
            stiffness=np.minimum(stiffness, k_max),
            damping=np.minimum(damping, d_max),
            preload=preload,
            inertia=inertia,
        )

    def _find_overlaps(self) -> list[tuple[int, int, int, int]]:
        """Pairs of fruit parts that interpenetrate in the scene pose.

        Each pair is (fruit i, link, fruit j, link). A scene may route a stem through another fruit
        (the contact solver would then blast the two apart on the first step); such pairs are
        excluded from collisions.
        """
        c = self.client
        p.performCollisionDetection(physicsClientId=c)
        pairs = set()
        for i in range(len(self.bodies)):
            for j in range(i + 1, len(self.bodies)):
                for point in p.getClosestPoints(
                    self.bodies[i], self.bodies[j], 0.0, physicsClientId=c
                ):
                    if point[8] < 0.0:  # contact distance: negative = penetration
                        pairs.add((i, point[3], j, point[4]))
        return sorted(pairs)

    def _ignore_overlaps(self) -> None:
        c = self.client
        for i, link_i, j, link_j in self.rest_overlaps:
            if self.bodies[i] is not None and self.bodies[j] is not None:
                p.setCollisionFilterPair(
                    self.bodies[i], self.bodies[j], link_i, link_j, 0, physicsClientId=c
                )

    @property
    def overlapping_parts(self) -> list[tuple[str, str, str, str]]:
        """Parts that overlap in the scene pose and do not collide.

        Each is a pair of parts, e.g. ('n1', 'stem', 'target', 'fruit').
        """
        part = {STEM_LINK: 'stem', FRUIT_LINK: 'fruit'}
        return [(self.ids[i], part.get(a, str(a)), self.ids[j], part.get(b, str(b)))
                for i, a, j, b in self.rest_overlaps]

    def _gravity_hold(self, body: int) -> np.ndarray:
        """Compute the loads holding the rest pose against gravity, shape (4,).

        They are the hinge torques and the slide force.

        Not ``calculateInverseDynamics``: pybullet's inverse dynamics ignores the base orientation
        of a fixed-base body (it returned zero for every inclined stem). At rest the three hinge
        axes are the base's axes, so the torques are the base-frame components of -sum_i (c_i -
        root) x m_i g; the slide along base z carries the stem and the fruit, so its force is
        -(m_stem + m_fruit) g . z_base.
        """
        c = self.client
        root, orientation = p.getBasePositionAndOrientation(body, physicsClientId=c)
        rotation = np.array(p.getMatrixFromQuaternion(orientation, physicsClientId=c)).reshape(
            3, 3
        )
        engine = p.getPhysicsEngineParameters(physicsClientId=c)
        gravity = np.array([engine[f'gravityAcceleration{axis}'] for axis in 'XYZ'])
        torque = np.zeros(3)
        carried = 0.0
        for link in range(FRUIT_LINK + 1):
            mass = p.getDynamicsInfo(body, link, physicsClientId=c)[0]
            com = np.array(
                p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=c)[0]
            )
            torque -= np.cross(com - np.array(root), mass * gravity)
            carried += mass if link >= STEM_LINK else 0.0
        return np.append(rotation.T @ torque, -carried * float(gravity @ rotation[:, 2]))

    def _refresh_arrays(self) -> None:
        """List the attached fruits' springs for the step.

        Each is (body, k, d, preload) of plain floats.
        """
        self._active = [i for i, body in enumerate(self.bodies) if body is not None]
        self._springs = [
            (
                self.bodies[i],
                self.hinges[i].stiffness.tolist(),
                self.hinges[i].damping.tolist(),
                self.hinges[i].preload.tolist(),
            )
            for i in self._active
        ]

    # -- stepping ---------------------------------------------------------------------------------
    def apply_springs(self) -> None:
        """Set this step's hinge torques ``preload - k r - d w``.

        pybullet clears them after each step.
        """
        c, joints = self.client, self._joints
        for body, k, d, preload in self._springs:
            states = p.getJointStates(body, joints, physicsClientId=c)
            # Plain floats: a handful of fruits, where numpy's per-call cost would dominate.
            tau = [t0 - ki * s[0] - di * s[1] for t0, ki, di, s in zip(preload, k, d, states)]
            p.setJointMotorControlArray(
                body, joints, p.TORQUE_CONTROL, forces=tau, physicsClientId=c
            )

    # -- queries ----------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.ids)

    def index(self, fruit_id: str) -> int:
        return self.scene.index(fruit_id)

    def attached(self, fruit_id: str) -> bool:
        """Whether the fruit still hangs on its stem (not cut)."""
        return self.bodies[self.index(fruit_id)] is not None

    def positions(self) -> np.ndarray:
        """Fruit centres now, shape (n, 3); NaN rows for fruits already cut."""
        c = self.client
        rows = [_CUT if body is None else p.getLinkState(body, FRUIT_LINK, physicsClientId=c)[0]
                for body in self.bodies]
        return np.array(rows, dtype=float).reshape(-1, 3)

    def position(self, fruit_id: str) -> np.ndarray:
        """Centre of one attached fruit, shape (3,)."""
        i = self.index(fruit_id)
        body = self.bodies[i]
        if body is None:
            raise KeyError(f'fruit {fruit_id} has been cut')
        return np.array(p.getLinkState(body, FRUIT_LINK, physicsClientId=self.client)[0])

    def hinge_angles(self, fruit_id: str) -> np.ndarray:
        """Joint angles of one attached fruit's hinge (bend x, bend y, twist), shape (3,)."""
        body = self.bodies[self.index(fruit_id)]
        return np.array(
            [s[0] for s in p.getJointStates(body, HINGE_JOINTS, physicsClientId=self.client)]
        )

    def compression(self, fruit_id: str) -> float:
        """How far one attached fruit's stem is buckled (shortened) now (m); 0 without buckling."""
        if not self._stem.buckling:
            return 0.0
        body = self.bodies[self.index(fruit_id)]
        return float(p.getJointState(body, SLIDE_JOINT, physicsClientId=self.client)[0])

    def fruit_index(self, body: int) -> int | None:
        """Index of the fruit whose body is ``body``, None for any other body."""
        return self._by_body.get(body)

    def body_of(self, fruit_id: str) -> int | None:
        return self.bodies[self.index(fruit_id)]

    # -- changes ----------------------------------------------------------------------------------
    def detach(self, fruit_id: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cut a fruit off: its body leaves the world.

        Returns
        -------
        position, linear_velocity : array, shape (3,)
            Of the fruit sphere at the cut.
        stem_end : array, shape (3,)
            Where the stem meets the fruit, for the stub the world leaves hanging.
        """
        i = self.index(fruit_id)
        body = self.bodies[i]
        if body is None:
            raise KeyError(f'fruit {fruit_id} has already been cut')
        c = self.client
        state = p.getLinkState(body, FRUIT_LINK, computeLinkVelocity=1, physicsClientId=c)
        position, velocity = np.array(state[0]), np.array(state[6])
        root = self.scene.stem_roots[i]
        along = position - root
        stem_end = root + along * (1.0 - self._fruit.radius / np.linalg.norm(along))
        p.removeBody(body, physicsClientId=c)
        del self._by_body[body]
        self.bodies[i] = None
        self._refresh_arrays()
        return position, velocity, stem_end

    def reset(self) -> list[int]:
        """Put every fruit back on its stem at the scene pose, at rest.

        Returns the re-created bodies.
        """
        c = self.client
        created = []
        for i, body in enumerate(self.bodies):
            if body is None:
                self._create(i)
                created.append(self.bodies[i])
            else:
                for j in self._joints:
                    p.resetJointState(body, j, 0.0, 0.0, physicsClientId=c)
        if created:
            self._ignore_overlaps()  # the filters named the bodies the cut removed
        self._refresh_arrays()
        return created

    def remove(self) -> None:
        """Take every fruit body out of the world.

        Their shapes stay: pybullet refuses to remove a collision shape a removed body used.
        """
        c = self.client
        for i, body in enumerate(self.bodies):
            if body is not None:
                p.removeBody(body, physicsClientId=c)
                self.bodies[i] = None
        self._by_body.clear()
        self._refresh_arrays()
