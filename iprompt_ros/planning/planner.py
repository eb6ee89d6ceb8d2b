"""The I-ProMP planner (Algorithm 2): SIP's pushes, two conditioned ProMPs, joint space, timing.

One plan, from ``start`` g_{t-1} to the ripe target g_t = p_ts:

1. SIP (Algorithm 1, :mod:`iprompt_ros.planning.sip`) chooses the pushes and their via-points.
2. Demonstrations from the start to end points about the target
   (:mod:`iprompt_ros.planning.demonstrations`).
3. MP1 (``promp.mp1_n_basis`` basis functions) learns the part [0, t1], MP2 the part [t1, T] (Eq.
   (3)).
4. MP1 is conditioned at the start (time 0) and at p_bs = p_ts - [0, 0, approach_offset] (time t1);
   MP2 at p_bs (time t1, so the phases meet), the pushing via-points (each push's contact then
   release, pushes in the order the rising funnel meets them) and the point just below the target,
   spread evenly over (t1, T), and the target (time T) (Eqs. (6)-(7), all points in one update; see
   ``mp2_interior``).
5. The mean path goes through the SCARA inverse kinematics, is clipped to the joint limits (the
   plan says where) and timed: as fast as the joint velocity and acceleration limits and the
   gripper's speed caps allow (``timing.mode: optimal``, :mod:`iprompt_ros.planning.timing`), or,
   as in the paper, slowed uniformly per phase until the joint limits hold (``timing.mode:
   uniform``).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable, Sequence

import numpy as np

from iprompt_ros.config.params import PlannerParams
from iprompt_ros.errors import NotPickableError, WorkspaceError
from iprompt_ros.planning.demonstrations import interpolation_matrix, make_demonstrations
from iprompt_ros.planning.kinematics import ScaraKinematics
from iprompt_ros.planning.occlusion import SweptVolume
from iprompt_ros.planning.picking import Plan, as_point, pick_order
from iprompt_ros.planning.plan_layout import FoldedFit, PlanLayout, LayoutStep, mp2_interior
from iprompt_ros.planning.promp import Conditioning, ProMP
from iprompt_ros.planning.scene import Scene
from iprompt_ros.planning.sip import SIPResult, plan_pushes
from iprompt_ros.planning.time_scaling import Differences, TimedJointPath, time_scale
from iprompt_ros.planning.timing import PathTiming, TimingLimits, for_the_controller


class IProMPPlanner:
    """Plans picks with I-ProMP. ``params`` default to ``config/planner.yaml``."""

    def __init__(self, params: PlannerParams | None = None) -> None:
        self.params = params if params is not None else PlannerParams.default()
        self.kinematics = ScaraKinematics(self.params.arm)
        pp = self.params.promp
        t1, total = pp.switch_time, pp.duration
        # Half of the samples in each phase: MP2 is short in time but carries the pushes.
        n1 = max(2, pp.n_steps // 2)
        n2 = max(2, pp.n_steps - n1)
        # includes t1: MP1 is fitted up to p_bs
        self._mp1_times = np.linspace(0.0, t1, n1 + 1)
        self._mp2_times = np.linspace(t1, total, n2)
        self._demo_times = np.concatenate([self._mp1_times, self._mp2_times])
        self._mp1_phases = self._mp1_times / t1
        self._mp2_phases = (self._mp2_times - t1) / (total - t1)
        # End-point offsets from the goal: the same for every plan (layout plus seeded noise).
        origin = np.zeros(3)
        offsets = make_demonstrations(
            origin,
            origin,
            np.array([0.0, total]),
            total,
            t1,
            pp.approach_offset,
            self.params.demos,
        ).ends
        self._offset_mean = offsets.mean(axis=0)
        centred = offsets - self._offset_mean
        self._offset_cov = centred.T @ centred / max(len(offsets) - 1, 1)
        self._offset_moment = centred.T @ centred / len(offsets)
        control_phases = (0.0, t1 / total, 1.0)
        self._mp1_interpolation = interpolation_matrix(
            control_phases, tuple(self._mp1_times / total)
        )
        self._mp2_interpolation = interpolation_matrix(
            control_phases, tuple(self._mp2_times / total)
        )
        self._mp1_folded = FoldedFit(
            self._mp1_template(), self._mp1_phases, self._mp1_interpolation
        )
        self._mp2_folded: dict[int, FoldedFit] = {}
        self._mp1_via_phases = np.array([0.0, 1.0])
        self._layouts: dict[int, PlanLayout] = {}
        self._mp1_step: LayoutStep | None = None
        self._mp2_steps: dict[tuple, LayoutStep] = {}
        self._timings: dict[int, PathTiming] = {}       # per layout (id), for timing.mode optimal
        tp = self.params.timing
        self._timing_limits = TimingLimits(
            self.kinematics.velocity_max,
            self.kinematics.acceleration_max,
            tp.push_speed_max,
            tp.target_speed_max,
        )

    def _mp1_template(self) -> ProMP:
        pp = self.params.promp
        return ProMP(pp.mp1_n_basis, pp.mp1_width, 3, pp.regularisation)

    def _mp2_template(self, n_basis: int) -> ProMP:
        pp = self.params.promp
        return ProMP(n_basis, pp.mp2_width, 3, pp.regularisation)

    def mp2_basis_count(self, n_via_points: int) -> int:
        """Basis functions MP2 gets for ``n_via_points`` conditioning points.

        The paper's 5 (``promp.mp2_n_basis``), or, with ``promp.mp2_grow_basis``, at least one per
        via-point: with fewer weights than via-points the conditioned mean cannot pass through them
        all (two pushes make 7 points; 5 basis functions miss them by up to 1.6 cm).
        """
        pp = self.params.promp
        return max(pp.mp2_n_basis, n_via_points) if pp.mp2_grow_basis else pp.mp2_n_basis

    # -- learning ---------------------------------------------------------------------------------
    def learn(self, start: np.ndarray, goal: np.ndarray, mp2_n_basis: int | None = None
              ) -> tuple[ProMP, ProMP]:
        """MP1 and MP2 learnt from the demonstrations from ``start (3,)`` to about ``goal (3,)``.

        This is the literal procedure: make the 100 demonstrations, fit each (Eq. (3)), take the
        mean and covariance of the weights. ``plan`` uses :meth:`learn_folded`, which gives the
        same ProMPs.
        """
        pp = self.params.promp
        demos = make_demonstrations(start, goal, self._demo_times, pp.duration, pp.switch_time,
                                    pp.approach_offset, self.params.demos)
        n1 = len(self._mp1_times)
        part1, part2 = demos.trajectories[:, :n1], demos.trajectories[:, n1:]
        mp1 = self._mp1_template().fit(np.broadcast_to(self._mp1_phases, part1.shape[:2]), part1)
        mp2 = self._mp2_template(mp2_n_basis or pp.mp2_n_basis).fit(
            np.broadcast_to(self._mp2_phases, part2.shape[:2]), part2)
        # Every demonstration leaves the same start, so the learnt Sigma_w is nearly singular there
        # and conditioning could not correct the fit's residual; a weak isotropic prior restores
        # that freedom.
        for mp in (mp1, mp2):
            mp.cov_w = mp.cov_w + pp.weight_prior_variance * np.eye(len(mp.cov_w))
        return mp1, mp2

    def learn_folded(self, start: np.ndarray, goal: np.ndarray, mp2_n_basis: int | None = None
                     ) -> tuple[ProMP, ProMP]:
        """Return the ProMPs of :meth:`learn`, from the demonstrations' statistics alone.

        A demonstration is a fixed linear map (the cubic RBF interpolation) of its three control
        points [start, end - lift, end], and Eq. (3) is linear in the demonstration, so each one's
        weights are ``G @ control`` with G = (lambda I + Psi^T Psi)^-1 Psi^T M fixed per phase. The
        end points differ from the goal by offsets that do not depend on start or goal (layout plus
        seeded noise), so mu_w, Sigma_w and Sigma_x follow from the offsets' mean and covariance:
        learning costs a few products.
        """
        pp = self.params.promp
        n_basis = mp2_n_basis or pp.mp2_n_basis
        if n_basis not in self._mp2_folded:
            self._mp2_folded[n_basis] = FoldedFit(self._mp2_template(n_basis), self._mp2_phases,
                                                  self._mp2_interpolation)
        lift = np.array([0.0, 0.0, pp.approach_offset])
        end = goal + self._offset_mean
        # (3 control points, 3 dims)
        control = np.stack([start, end - lift, end])
        return tuple(
            folded.promp(control, self._offset_cov, self._offset_moment, pp.weight_prior_variance)
            for folded in (self._mp1_folded, self._mp2_folded[n_basis])
        )  # type: ignore[return-value]

    # -- planning ---------------------------------------------------------------------------------
    def plan(self, start: Sequence[float] | np.ndarray, target_id: str, scene: Scene) -> Plan:
        """Plan the pick of ``target_id`` starting from the Cartesian point ``start``.

        Raises
        ------
        TargetError, WorkspaceError, ShapeError, IPrompError
            The target is missing or unripe, a point the plan must reach is outside the workspace,
            or an input is malformed.
        NotPickableError
            A fruit in the funnel's way cannot be pushed clear (``sip.strategy: geometric``).
        """
        began = time.perf_counter()
        pp = self.params.promp
        start = as_point('start', start)
        rise = self.target_rise(scene, target_id)
        return self._sip_then(scene, target_id, pp.approach_offset,
                              lambda sip: self._plan_through(start, target_id, sip, began, rise))

    def target_rise(self, scene: Scene, target_id: str) -> float:
        """How far above its estimate the plan ends at the target (m).

        ``tracking.target_rise_sigmas`` of the estimate's sigma (``Scene.sigmas``; 0 for the
        truth). The funnel's beams end the rise as soon as the fruit is inside, so a fruit
        estimated too low is still swallowed, and one estimated right is met as before.
        """
        if target_id not in scene:
            return 0.0
        return float(self.params.tracking.target_rise_sigmas
                     * scene.sigmas[scene.index(target_id)])

    def _sip_then(self, scene: Scene, target_id: str, approach_offset: float,
                  build: Callable[[SIPResult], Plan]) -> Plan:
        """Take SIP's decisions for ``target_id``, then ``build`` a plan through them.

        Near the edge of the workspace a passage (SIP does not ask the kinematics about it) or the
        path through it can leave the arm's reach: then SIP decides again without passages, and
        pushing the same fruits keeps closer to the target's axis.
        """
        params = self.params
        sip = plan_pushes(scene, target_id, params.gripper, params.sip, approach_offset,
                          self.kinematics.reachable)
        try:
            return build(sip)
        except WorkspaceError:
            if not sip.passages:
                raise
        sip = plan_pushes(
            scene,
            target_id,
            params.gripper,
            dataclasses.replace(params.sip, passages=False),
            approach_offset,
            self.kinematics.reachable,
        )
        return build(sip)

    def _plan_through(
        self, start: np.ndarray, target_id: str, sip: SIPResult, began: float, rise: float = 0.0
    ) -> Plan:
        """Algorithm 2 after SIP: conditioning through SIP's via-points, IK, timing."""
        params, pp = self.params, self.params.promp
        target, interior_points, kinds, layout, mp2_var = self._mp2_via_points(target_id, sip,
                                                                               rise)
        approach = target - np.array([0.0, 0.0, pp.approach_offset])
        kin = self.kinematics
        mp1, mp2 = self.learn_folded(start, target, self.mp2_basis_count(len(layout.via_phases)))
        mp1_step, mp2_step = self._conditionings(mp1, mp2, layout, mp2_var)
        mp1 = mp1_step.conditioning.apply(mp1, np.stack([start, approach]))
        mp2_points = np.concatenate([approach[None], interior_points, target[None]])
        mp2 = mp2_step.conditioning.apply(mp2, mp2_points)
        positions = np.concatenate([mp1.mean(self._mp1_phases[:-1]), mp2.mean(layout.grid)])
        # Psi Sigma_w* Psi^T is the same for every plan of this layout: only Sigma_x, the fit's
        # residual, is the plan's own (Eq. (4)).
        covariances = np.concatenate(
            [mp1_step.path_cov + mp1.obs_cov, mp2_step.path_cov + mp2.obs_cov]
        )

        checks = np.concatenate([[target, approach, start], interior_points])
        names = [f'target {target_id}', f'approach point p_bs of {target_id}', 'start',
                 *(f'via-point {kind}' for kind in kinds)]
        joints, clipped = self._joint_path(
            checks, names, positions, f'the planned path to {target_id}'
        )
        if params.timing.mode == 'optimal':
            path_timing = self._timings.get(id(layout))
            if path_timing is None:
                path_timing = PathTiming.for_plan(
                    layout.nominal_times,
                    int(layout.differences.starts[1]),
                    params.timing.junction_refinement,
                )
                self._timings[id(layout)] = path_timing
            timed = path_timing.time(joints, self._timing_limits, kin)
        else:
            timed = time_scale(
                layout.nominal_times,
                joints,
                kin.velocity_max,
                kin.acceleration_max,
                differences=layout.differences,
            )
        timed = for_the_controller(timed, kin)

        via_points = np.concatenate([start[None], mp2_points])
        return self._assembled(
            sip, start, approach, timed, positions, covariances, via_points, layout.via_index,
            ('start', 'approach', *kinds, 'target'), clipped, began, params.timing.mode,
        )

    def _mp2_via_points(self, target_id: str, sip: SIPResult, rise: float = 0.0
                        ) -> tuple[np.ndarray, np.ndarray, list[str], 'PlanLayout', tuple]:
        """Return MP2's via-points from SIP's decisions (Algorithm 2), refusing a blocked target.

        The target (``rise`` m above SIP's, :meth:`target_rise`), the interior points (k, 3)
        between p_bs and it and their kinds, the layout of their phases and the desired variances
        of MP2's via-points (k + 2,).
        """
        pp = self.params.promp
        if sip.blocked:
            reasons = '; '.join(
                f'{d.fruit_id}: {d.reason}' for d in sip.decisions if d.action == 'blocked'
            )
            raise NotPickableError(
                f'{target_id} is not pickable cleanly: {reasons}', sip.blocked, sip
            )
        below = sip.target_position - np.array(
            [0.0, 0.0, self.params.gripper.fruit_radius_max + pp.below_target_margin]
        )
        target = sip.target_position + np.array([0.0, 0.0, rise])
        interior_points, kinds, variances = mp2_interior(
            sip.pushes,
            below if self.params.sip.pushing else None,
            pp.push_variance,
            pp.desired_variance,
            sip.passages,
        )
        layout = self._mp2_layout(len(interior_points))
        return target, interior_points, kinds, layout, (
            pp.desired_variance, *variances, pp.desired_variance
        )

    def _joint_path(self, checks: np.ndarray, names: list[str], positions: np.ndarray,
                    what: str) -> tuple[np.ndarray, np.ndarray]:
        """Return the joints of ``positions (n, 3)`` clipped to the limits, and which were clipped.

        One IK call for the points that must be reached exactly (``checks (k, 3)``, ``names``) and
        the whole path, one clip to the joint limits: the former must not need it, the latter
        reports how many samples did.
        """
        kin = self.kinematics
        try:
            joints, clipped = kin.clip(kin.inverse(np.concatenate([checks, positions])))
        except WorkspaceError:
            kin.check_reachable(checks, names)
            raise WorkspaceError(
                f'{what} leaves the arm\'s reach'
            ) from None
        if clipped[:len(checks)].any():
            # raises unless they were within rounding of a limit
            kin.check_reachable(checks, names)
        return joints[len(checks):], clipped[len(checks):]

    def _assembled(self, sip: SIPResult, start: np.ndarray, approach: np.ndarray,
                   timed: TimedJointPath, positions: np.ndarray, covariances: np.ndarray,
                   via_points: np.ndarray, via_index: np.ndarray, via_kinds: tuple,
                   clipped: np.ndarray, began: float, timing: str) -> Plan:
        """Return the Plan of a timed path through ``via_points`` at samples ``via_index``."""
        return Plan(
            target_id=sip.target_id,
            start=start,
            target=sip.target_position.copy(),
            approach_point=approach,
            times=timed.times,
            positions=positions,
            covariances=covariances,
            via_points=via_points,
            via_times=timed.times[via_index],
            via_kinds=via_kinds,
            via_errors=np.linalg.norm(positions[via_index] - via_points, axis=1),
            pushes=sip.pushes,
            sip=sip,
            joint_names=self.params.arm.joint_names,
            joint_positions=timed.positions,
            joint_velocities=timed.velocities,
            joint_accelerations=timed.accelerations,
            time_scales=timed.scales,
            clipped_samples=int(np.count_nonzero(clipped)),
            plan_time_s=time.perf_counter() - began,
            timing=timing,
        )

    def _conditionings(self, mp1: ProMP, mp2: ProMP, layout: 'PlanLayout', mp2_variances: tuple
                       ) -> tuple['LayoutStep', 'LayoutStep']:
        """Return prepared Eqs. (6)-(7) for MP1 and MP2 with this layout, and the path covariances.

        Sigma_w is the same for every plan (``learn_folded``), and so are the phases and Sigma_x*
        of a layout: the gains and Sigma_w* are computed once, then each plan only updates its
        mean.
        """
        pp = self.params.promp
        if self._mp1_step is None or self._mp1_step.conditioning.prior_cov is not mp1.cov_w:
            conditioning = mp1.prepare_condition(self._mp1_via_phases, pp.desired_variance)
            self._mp1_step = LayoutStep(
                conditioning, self._path_cov(mp1, conditioning, self._mp1_phases[:-1])
            )
        key = (id(layout), mp2.n_basis, mp2_variances)
        step = self._mp2_steps.get(key)
        if step is None or step.conditioning.prior_cov is not mp2.cov_w:
            conditioning = mp2.prepare_condition(layout.via_phases, np.array(mp2_variances))
            step = LayoutStep(conditioning, self._path_cov(mp2, conditioning, layout.grid))
            self._mp2_steps[key] = step
        return self._mp1_step, step

    @staticmethod
    def _path_cov(promp: ProMP, conditioning: Conditioning, phases: np.ndarray) -> np.ndarray:
        """Psi_t^T Sigma_w* Psi_t at ``phases``, without Sigma_x: shape (n, 3, 3)."""
        conditioned = promp.copy_with(promp.mean_w, conditioning.cov_w)
        conditioned.obs_cov = np.zeros_like(promp.obs_cov)     # the plan adds its own
        return conditioned.cov(phases)

    def _mp2_layout(self, n_interior: int) -> 'PlanLayout':
        """Return the phases and sample grid of a plan with ``n_interior`` MP2 via-points.

        They lie between p_bs and the target.

        The grid holds the via-points' own phases, so the sampled path passes through every
        via-point at a sample; it depends only on the count, so it is built once per count.
        """
        layout = self._layouts.get(n_interior)
        if layout is None:
            pp = self.params.promp
            t1, total = pp.switch_time, pp.duration
            via_phases = np.concatenate(
                [[0.0], np.arange(1, n_interior + 1) / (n_interior + 1), [1.0]]
            )
            # The via-points' phases replace grid samples that fall (almost) on them: times stay
            # increasing.
            apart = np.abs(self._mp2_phases[:, None] - via_phases[None, :]).min(axis=1) > 1e-9
            grid = np.sort(np.concatenate([self._mp2_phases[apart], via_phases]))
            n1 = len(self._mp1_phases) - 1
            nominal_times = np.concatenate([self._mp1_times[:-1], t1 + grid * (total - t1)])
            via_index = np.concatenate([[0], n1 + np.searchsorted(grid, via_phases)])
            layout = PlanLayout(
                via_phases,
                grid,
                nominal_times,
                via_index,
                Differences(nominal_times, [slice(0, n1), slice(n1, len(nominal_times))]),
            )
            self._layouts[n_interior] = layout
        return layout

    def plan_all(self, scene: Scene,
                 start: Sequence[float] | np.ndarray | None = None) -> list[Plan]:
        """Cyclic picking: every ripe fruit in :func:`pick_order`, each from the previous target.

        The order takes the nearest one next, as planner_node picks; each pick starts at the
        previous target. A picked fruit is gone from the scene for the picks after it.
        """
        current = as_point('start', self.params.arm.home_position if start is None else start)
        plans = []
        remaining = scene
        for target_id in pick_order(scene, current):
            plan = self.plan(current, target_id, remaining)
            plans.append(plan)
            current = plan.target
            if len(remaining) > 1:
                remaining = remaining.without([target_id])
        return plans

    # -- closed loop ------------------------------------------------------------------------------
    def plan_rest(
        self, position: Sequence[float] | np.ndarray, target_id: str, scene: Scene
    ) -> Plan:
        """Return the rest of a pick from the arm's Cartesian ``position (3,)``, part-way up MP2.

        It is MP2 alone, conditioned at phase 0 on ``position`` instead of p_bs, then through the
        via-points SIP chooses for ``scene`` (the detections now) above it, the point below the
        target and the target.

        SIP sees the funnel's column from the arm's altitude up (``approach_offset`` = the target's
        height above the arm), so fruits the opening has already risen past are left alone. The
        plan's ``approach_point`` and first via-point are ``position``; its one time scale is
        MP2's. Used by :mod:`iprompt_ros.behaviour.closed_loop`; the arm must be below the point
        under the target.

        Raises
        ------
        The errors of :meth:`plan`; WorkspaceError also when ``position`` is not below the point
        under the target.
        """
        began = time.perf_counter()
        params, pp = self.params, self.params.promp
        position = as_point('position', position)
        if target_id not in scene:
            # raises the TargetError
            plan_pushes(scene, target_id, params.gripper, params.sip)
        target = scene.fruit(target_id).position
        below_z = target[2] - params.gripper.fruit_radius_max - pp.below_target_margin
        if not position[2] < below_z - 1e-3:
            raise WorkspaceError(
                f'the arm at z = {position[2]:.4f} m is not below the point under '
                f'{target_id} (z = {below_z:.4f} m): nothing is left to re-plan'
            )
        rise = float(target[2] - position[2])
        scene = self._not_yet_passed(scene, target_id, position, rise)
        lift = self.target_rise(scene, target_id)
        return self._sip_then(scene, target_id, rise,
                              lambda sip: self._plan_rest_through(position, target_id, sip, began,
                                                                  lift))

    def _not_yet_passed(
        self, scene: Scene, target_id: str, position: np.ndarray, rise: float
    ) -> Scene:
        """``scene`` without the fruits the opening at ``position (3,)`` has risen past.

        Those fruits are wholly below it, their stem out of the funnel's column from the opening's
        altitude up.
        """
        r_g, r_f = self.params.gripper.opening_radius, self.params.gripper.fruit_radius_max
        fruits, roots = scene.positions, scene.stem_roots
        below = (fruits[:, 2] + r_f < position[2]) & (np.asarray(scene.ids) != target_id)
        if not below.any():
            return scene
        # Where each stem crosses the opening's altitude: the part of it the funnel can still
        # catch.
        s = (position[2] - fruits[below, 2]) / (roots[below, 2] - fruits[below, 2])
        crossing = fruits[below] + s[:, None] * (roots[below] - fruits[below])
        volume = SweptVolume.of_target(scene.fruit(target_id).position, rise, r_g)
        caught = volume.stem_intrudes(crossing, roots[below], self.params.sip.occlusion_margin)
        passed = [fruit_id for fruit_id, c in zip(np.asarray(scene.ids)[below], caught) if not c]
        return scene.without(passed) if passed else scene

    def _plan_rest_through(self, position: np.ndarray, target_id: str, sip: SIPResult,
                           began: float, rise: float = 0.0) -> Plan:
        """:meth:`_plan_through` for MP2 alone, from ``position``."""
        pp = self.params.promp
        target, interior_points, kinds, layout, mp2_var = self._mp2_via_points(target_id, sip,
                                                                               rise)
        kin = self.kinematics
        mp1, mp2 = self.learn_folded(
            position, target, self.mp2_basis_count(len(layout.via_phases))
        )
        _, mp2_step = self._conditionings(mp1, mp2, layout, mp2_var)
        via_points = np.concatenate([position[None], interior_points, target[None]])
        mp2 = mp2_step.conditioning.apply(mp2, via_points)
        positions = mp2.mean(layout.grid)
        covariances = mp2_step.path_cov + mp2.obs_cov

        checks = np.concatenate([[target, position], interior_points])
        names = [f'target {target_id}', 'start', *(f'via-point {kind}' for kind in kinds)]
        joints, clipped = self._joint_path(
            checks, names, positions, f'the re-planned path to {target_id}'
        )
        timed = time_scale(layout.grid * (pp.duration - pp.switch_time), joints, kin.velocity_max,
                           kin.acceleration_max)
        timed = for_the_controller(timed, kin)
        via_index = np.searchsorted(layout.grid, layout.via_phases)
        return self._assembled(
            sip, position, position.copy(), timed, positions, covariances, via_points, via_index,
            ('start', *kinds, 'target'), clipped, began, 'uniform',
        )
