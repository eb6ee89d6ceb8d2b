"""What a plan must pass before the arm moves.

Its cost is checked before it is made and its quality after, the detections it is made from for
physical plausibility, and parameter sets before they are taken.

Parameters inside their declared ranges can still combine into a planner that cannot work: a basis
of 50 narrow functions on ten samples without regularisation is singular (LinAlgError),
``promp.n_steps`` = 100000 makes the next plan's finite-difference operators
(``time_scaling.Differences``, two dense n x n matrices) 160 GB. :func:`plan_cost` estimates a
plan's memory and work from the parameters alone, before anything is allocated;
:class:`BoundedPlanner` refuses a plan beyond its :class:`PlanBudget` and turns numerical failures
into :class:`~iprompt_ros.errors.PlanError`; :func:`build_planner` builds what a parameter set
would build and plans the reference scenes with it, so that a set is refused with its reason
instead of failing later (planner_node and ``iprompt-plan`` alike). ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from iprompt_ros.config.params import PlannerParams
from iprompt_ros.config.resources import config_path
from iprompt_ros.errors import IPrompError, ParameterError, PlanError, SceneError
from iprompt_ros.planning.kinematics import ScaraKinematics
from iprompt_ros.planning.picking import Plan
from iprompt_ros.planning.planner import IProMPPlanner
from iprompt_ros.planning.promp import clear_basis_caches
from iprompt_ros.planning.scene import Scene

#: Failures of the numerics that bad parameters (not bad detections) cause; each becomes a
#: PlanError.
NUMERICAL_ERRORS = (np.linalg.LinAlgError, FloatingPointError, ZeroDivisionError, OverflowError,
                    MemoryError, ValueError)
#: Scenes every parameter set is tried on before it is accepted (bundled, each with a ripe
#: ``target``): two pushes (five MP2 interior via-points), and none.
REFERENCE_SCENES = ('fig7b', 'c_i_below')


@dataclass(frozen=True)
class PlanBudget:
    """The largest plan a planner may make: bytes of its arrays and floating-point operations.

    The defaults allow about 1,250 samples per plan (``promp.n_steps``) with the optimal timing,
    whose spline operator is the largest array (3,300 with ``timing.mode: uniform``), 11 times what
    the default parameters make (110 samples); a planner at the budget takes about 0.7 s to build
    and plan, 0.02 s for each further plan (measured on this project's 2-core machine).
    """

    bytes: float = 256 * 2 ** 20
    flops: float = 5e8


@dataclass(frozen=True)
class PlanCost:
    """Estimated peak memory (bytes) and work (floating-point operations) of one plan.

    Both are upper bounds.
    """

    bytes: float
    flops: float

    def excess(self, budget: PlanBudget) -> str | None:
        """Why this cost is over ``budget``, or None."""
        over = []
        if self.bytes > budget.bytes:
            over.append(
                f'{self.bytes / 2 ** 20:.0f} MiB of arrays (budget {budget.bytes / 2 ** 20:.0f} '
                'MiB)'
            )
        if self.flops > budget.flops:
            over.append(f'{self.flops / 1e9:.3g} GFLOP (budget {budget.flops / 1e9:.3g} GFLOP)')
        return ' and '.join(over) or None


def _phase_cost(samples: int, n_basis: int, n_points: int) -> tuple[float, float]:
    """Elements and operations of one ProMP phase: fit, conditioning, path covariance.

    The conditioning is on ``n_points`` points.
    """
    k, d, m = n_basis, 3 * n_basis, 3 * n_points
    # basis, its outer products (+ temporary), cov
    elements = (samples * (k + 2 * k * k + 9 + 6)
                # Sigma_w (+ copies), H, gain, innovation
                + 5 * d * d + 2 * d * m + m * m + 9 * k * k)
    flops = (samples * (2 * k * k + 6 * k + 18 * k * k)        # Psi^T Psi, the folded fit, cov()
             + k ** 3 + 2 * d * d * m + 2 * m * m * d + m ** 3 + 2 * d * d * m)
    return elements, flops


def _timing_cost(params: PlannerParams, n: int) -> tuple[float, float]:
    """Elements and operations of building and applying ``PathTiming.for_plan`` to ``n`` samples.

    Its grid has m = n + 2 (junction_refinement - 1) points. ``CubicSpline(times, eye(n))`` is a
    spline of n columns: building it peaks at about 12 n^2 elements (its 4 (n-1) n coefficients,
    slopes and the banded solve's right-hand sides; measured 12.0 n^2 for n = 100..1200),
    evaluating its two derivatives on the grid beside the coefficients at 4 n^2 + 6 n m (two (m, n)
    results, their concatenation, its contiguous transpose, which the timing keeps); the passes are
    linear in m.
    """
    if params.timing.mode != 'optimal':
        return 0.0, 0.0
    m = n + 2 * (params.timing.junction_refinement - 1)
    elements = max(12 * n * n, 4 * n * n + 6 * n * m) + 150 * m
    # solve, evaluation, q^T @ operator, passes
    flops = 30 * n * n + 24 * n * m + 6 * n * m + 500 * m
    return float(elements), float(flops)


def plan_cost(params: PlannerParams, n_interior: int = 0) -> PlanCost:
    """Upper bound of the memory and work of a plan with ``n_interior`` MP2 via-points.

    The via-points are the pushes' contact and release points and the below-target point. The bound
    holds under ``params`` and is computed before anything is allocated.

    It follows ``IProMPPlanner``: n1 = n_steps // 2 MP1 samples, n2 = n_steps - n1 MP2 samples plus
    the via-points' own, two dense (n x n) finite-difference matrices over all n samples, MP2's
    basis grown to one function per via-point (``promp.mp2_grow_basis``), the optimal timing's
    spline operator (``timing.mode: optimal``, :func:`_timing_cost`), the demonstrations' end-point
    offsets (``demos.n_nominal`` x ``demos.n_samples``) made when the planner is built.
    """
    pp = params.promp
    n1 = max(2, pp.n_steps // 2)
    n2 = max(2, pp.n_steps - n1) + n_interior + 2
    n = n1 + n2
    mp2_points = n_interior + 2
    k2 = max(pp.mp2_n_basis, mp2_points) if pp.mp2_grow_basis else pp.mp2_n_basis
    e1, f1 = _phase_cost(n1 + 1, pp.mp1_n_basis, 2)
    e2, f2 = _phase_cost(n2, k2, mp2_points)
    demos = params.demos.n_nominal * params.demos.n_samples
    e3, f3 = _timing_cost(params, n)
    # Differences: velocity and acceleration operators
    elements = (2 * n * n
                + 40 * n                          # path, joints, their derivatives, IK temporaries
                # the phases, the timing; the demonstrations' ends
                + e1 + e2 + e3 + 60 * demos)
    # the two products of time_scale; building the operators
    flops = (12 * n * n + 2e3 * n
             + f1 + f2 + f3 + 100 * demos)
    # 1.5: numpy's temporaries beside the arrays counted (measured peak / estimate < 0.7, see the
    # tests)
    return PlanCost(bytes=1.5 * 8 * elements + 2 ** 20, flops=float(flops))


def check_cost(params: PlannerParams, budget: PlanBudget, n_interior: int = 0) -> None:
    """Raise PlanError if a plan with ``n_interior`` MP2 via-points would exceed ``budget``."""
    excess = plan_cost(params, n_interior).excess(budget)
    if excess is not None:
        raise PlanError(f'a plan with {n_interior} interior via-points would need {excess} '
                        f'(promp.n_steps = {params.promp.n_steps}, MP2 basis functions '
                        f'{params.promp.mp2_n_basis}, demonstrations '
                        f'{params.demos.n_nominal * params.demos.n_samples})')


class BoundedPlanner(IProMPPlanner):
    """An :class:`IProMPPlanner` that refuses, before allocating it, any plan beyond ``budget``.

    It also raises PlanError where the numerics fail (LinAlgError, MemoryError, ...), so that a
    caller handling IPrompError handles every way a plan can fail on its input.

    Raises
    ------
    ParameterError
        Building the planner itself would exceed the budget or fails numerically.
    """

    def __init__(
        self, params: PlannerParams | None = None, budget: PlanBudget = PlanBudget()
    ) -> None:
        params = params if params is not None else PlannerParams.default()
        self.budget = budget
        try:
            check_cost(params, budget)
            super().__init__(params)
        except PlanError as exc:
            raise ParameterError(str(exc)) from None
        except IPrompError:
            raise
        except NUMERICAL_ERRORS as exc:
            raise ParameterError(
                f'these parameters make the planner fail: {type(exc).__name__}: {exc}'
            ) from None

    def _mp2_layout(self, n_interior: int):
        # The first plan with this many via-points builds its layout (the n x n operators): check
        # first.
        if n_interior not in self._layouts:
            check_cost(self.params, self.budget, n_interior)
        return super()._mp2_layout(n_interior)

    def plan(self, start, target_id: str, scene: Scene) -> Plan:
        try:
            return super().plan(start, target_id, scene)
        except IPrompError:
            raise
        except NUMERICAL_ERRORS as exc:
            raise PlanError(
                f'numerical failure planning {target_id}: {type(exc).__name__}: {exc}'
            ) from None


# -- quality --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlanQuality:
    """How close what the arm will execute comes to the points the plan had to reach.

    Attributes
    ----------
    errors : array, shape (m,)
        Distance (m) from the executed path (forward kinematics of the planned joints, after
        clipping to the joint limits) to each via-point at its time; the plan's own ``via_errors``
        are those of the Cartesian mean before inverse kinematics and clipping.
    kinds : tuple of str, length m
    target_miss : float
        The last error: how far the arm ends from the target (m).
    """

    errors: np.ndarray
    kinds: tuple[str, ...]
    target_miss: float

    @property
    def worst(self) -> tuple[str, float]:
        i = int(np.argmax(self.errors))
        return self.kinds[i], float(self.errors[i])


def plan_quality(plan: Plan, kinematics: ScaraKinematics) -> PlanQuality:
    """Return the executed path's distance to every via-point of ``plan``."""
    index = np.searchsorted(plan.times, plan.via_times)
    executed = kinematics.forward(plan.joint_positions[np.minimum(index, len(plan.times) - 1)])
    errors = np.maximum(np.linalg.norm(executed - plan.via_points, axis=1), plan.via_errors)
    return PlanQuality(errors=errors, kinds=plan.via_kinds, target_miss=float(errors[-1]))


def check_quality(plan: Plan, kinematics: ScaraKinematics, tolerance: float) -> PlanQuality:
    """Return the plan's quality.

    Raises PlanError if it passes a via-point (or ends) further than ``tolerance`` (m).
    """
    quality = plan_quality(plan, kinematics)
    kind, error = quality.worst
    if not error <= tolerance:  # NaN fails too
        raise PlanError(
            f'the plan to {plan.target_id} misses its {kind} point by {error * 1e3:.2f} mm '
            f'(target by {quality.target_miss * 1e3:.2f} mm), beyond plan_tolerance '
            f'{tolerance * 1e3:.2f} mm'
        )
    return quality


# -- detections -----------------------------------------------------------------------------------
def check_plausible(scene: Scene, fruit_radius: float, overlap_tolerance: float) -> None:
    """Refuse (SceneError) two fruits inside each other.

    They are inside each other when their centres are closer than
    ``2 fruit_radius - overlap_tolerance`` (``gripper.fruit_radius_max`` and the node's tolerance).
    """
    least = 2.0 * fruit_radius - overlap_tolerance
    if least <= 0.0 or len(scene) < 2:
        return
    if len(scene) <= 64:
        difference = scene.positions[:, None, :] - scene.positions[None, :, :]
        distance = np.sqrt((difference * difference).sum(axis=2))
        distance[np.diag_indices(len(scene))] = np.inf
        i, j = np.unravel_index(int(np.argmin(distance)), distance.shape)
        if distance[i, j] >= least:
            return
    else:
        pairs = scene.kdtree.query_pairs(least, output_type='ndarray')
        if not len(pairs):
            return
        gaps = np.linalg.norm(scene.positions[pairs[:, 0]] - scene.positions[pairs[:, 1]], axis=1)
        i, j = pairs[int(np.argmin(gaps))]
    gap = float(np.linalg.norm(scene.positions[i] - scene.positions[j]))
    raise SceneError(
        f'fruits {scene.ids[min(i, j)]} and {scene.ids[max(i, j)]} are {gap * 1e3:.1f} mm apart: '
        f'fruits of radius up to {fruit_radius * 1e3:.1f} mm cannot be closer than '
        f'{least * 1e3:.1f} mm (2 gripper.fruit_radius_max - overlap_tolerance)'
    )


#: Stamps this far (s, a day) from the node's clock were taken on another clock.
OTHER_CLOCK = 86400.0


def check_stamp(stamp: float, now: float, max_age: float, max_ahead: float) -> None:
    """Refuse (SceneError) detections stamped too long before ``now`` or after it.

    Too long: more than ``max_age`` s before ``now`` or more than ``max_ahead`` s after it (all in
    seconds of the node's clock).
    """
    age = now - stamp
    if not math.isfinite(age):
        raise SceneError(
            f'detections stamped {stamp!r} cannot be compared with the clock ({now!r})'
        )
    # Days apart: not a late frame but another clock (wall-clock stamps on a simulation's time,
    # or the other way round). Say how to stamp them.
    hint = ('; stamped on another clock than the node\'s? Stamp detections on the node\'s '
            'clock: the /clock of the simulation (or bag) with use_sim_time true, the system '
            'clock with it false' if abs(age) > OTHER_CLOCK else '')
    if age > max_age:
        raise SceneError(f'detections stamped {stamp:.3f} s are {age:.3f} s old, beyond '
                         f'max_detection_age {max_age:g} s{hint}')
    if -age > max_ahead:
        raise SceneError(
            f'detections stamped {stamp:.3f} s are {-age:.3f} s in the future of the clock '
            f'({now:.3f} s), beyond max_clock_skew {max_ahead:g} s{hint}'
        )


# -- parameter sets -------------------------------------------------------------------------------
def plan_budget(value: Callable[[str], Any]) -> PlanBudget:
    """Return the plan budget of planner_node's parameters ``value(name)`` gives.

    The budget is ``plan_memory_limit`` (MiB) and ``plan_work_limit`` (Gflop).
    """
    return PlanBudget(
        bytes=value('plan_memory_limit') * 2**20, flops=value('plan_work_limit') * 1e9
    )


def reference_scenes() -> list[tuple[str, Scene]]:
    """Return the bundled scenes of :data:`REFERENCE_SCENES`, by name."""
    return [(name, Scene.from_yaml(config_path('scenes', f'{name}.yaml')))
            for name in REFERENCE_SCENES]


def build_planner(params: PlannerParams, budget: PlanBudget, tolerance: float,
                  references: Sequence[tuple[str, Scene]] = ()) -> BoundedPlanner:
    """Return the planner ``params`` give, tried on ``references`` from ``arm.home_position``.

    Each reference is a name and a scene with a ripe ``target``. Raises ParameterError saying why
    if the planner cannot be built within ``budget``, fails numerically or plans a reference scene
    beyond ``tolerance``.

    A reference the arm cannot reach under these parameters (an arm of other dimensions) says
    nothing about them and is skipped. The basis caches are cleared first: the old grids are of no
    further use.
    """
    clear_basis_caches()
    try:
        planner = BoundedPlanner(params, budget)
        for name, scene in references:
            try:
                plan = planner.plan(params.arm.home_position, 'target', scene)
            except PlanError as exc:
                raise ParameterError(f'reference scene {name}: {exc}') from None
            except IPrompError:
                continue
            try:
                check_quality(plan, planner.kinematics, tolerance)
            except PlanError as exc:
                raise ParameterError(f'reference scene {name}: {exc}') from None
    except ParameterError:
        clear_basis_caches()                       # what the refused set cached
        raise
    return planner
