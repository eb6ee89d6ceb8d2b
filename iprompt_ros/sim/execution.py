"""Trajectory execution on the simulated harvester, as joint_trajectory_controller executes goals.

No ROS is needed. docs/controller.md is the user's description of these semantics.

How a goal is judged lives here, in two places of one class:

* before it runs, :meth:`TrajectoryExecutor.judge`: the message's rules
  (:func:`~iprompt_ros.control.trajectory_goals.parse_trajectory`: joints, limits, times, stamps),
  its tolerances (:func:`~iprompt_ros.control.trajectory_goals.resolve_tolerances`) and the physics
  of its reference (:class:`~iprompt_ros.sim.goal_guard.GoalGuard`: table tops, efforts); a refusal
  is a :class:`~iprompt_ros.errors.GoalError` with the result's code and text;
* while it runs, after every physics step (:meth:`TrajectoryExecutor.step`): its start (a header
  stamp in the future), the pick it drives (a scene loaded: the pick's end decides the goal), the
  path tolerance until the last point, then the goal tolerance within ``goal_time`` after it.

Every execution ends once, with an :class:`Ending` (error code, text, terminal state) handed to
``on_end``; a pick that ends is handed to ``on_report``. The node wires ROS to it: goal handles,
feedback messages, logs. A new trajectory preempts the one that runs (the old one ends aborted);
a pick approaching its target goes on along the new trajectory, as :meth:`Harvester.preempt` does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from iprompt_ros.config.params import ArmParams
from iprompt_ros.control.trajectory_goals import (ParsedTrajectory, Tolerances, check_limits,
                                                  check_speeds, parse_trajectory,
                                                  resolve_tolerances, violation)
from iprompt_ros.errors import (ERROR_NAMES, GOAL_TOLERANCE_VIOLATED, INVALID_GOAL,
                                PATH_TOLERANCE_VIOLATED, SUCCESSFUL, GoalError)
from iprompt_ros.sim.controller import ControllerState, JointTrajectory
from iprompt_ros.sim.goal_guard import ArmClash, TableContact, first_clash
from iprompt_ros.sim.harvester import APPROACH, Harvester, PickResult

#: Terminal states of an execution (those of an action goal).
SUCCEEDED, ABORTED, CANCELED = 'succeeded', 'aborted', 'canceled'


def clash_error(harvester: Harvester, clash: ArmClash) -> GoalError:
    """Return the refusal of a goal whose reference comes too near another arm."""
    name = harvester.model.name if harvester.model is not None else 'the arm'
    near = ("the rest of the other arm's running goal" if clash.on_path
            else 'where the other arm stands')
    return GoalError(INVALID_GOAL, (
        f'{name} would come within {clash.gap:.3f} m of {clash.other} along the row '
        f'({"overlapping it" if clash.gap < 0 else "gap between their links"}, each padded by '
        f'half its width) at {clash.time:.3f} s, joints '
        f'{np.round(clash.positions, 4).tolist()}, near {near}; controller.arm_clearance is '
        f'{harvester.sim.controller.arm_clearance:g} m'))


def refuse_clash(harvester: Harvester, times: np.ndarray, positions: np.ndarray) -> None:
    """Raise GoalError when a reference comes too near another arm.

    ``times (n,)`` and ``positions (n, 3)``, against where the other arms stand and the rest of
    their running goals
    (:func:`~iprompt_ros.sim.goal_guard.first_clash`); nothing on a single arm.
    """
    if harvester.model is None or not harvester.others:
        return
    clash = first_clash(harvester.model, times, positions, harvester.other_arms(),
                        harvester.sim.controller.arm_clearance)
    if clash is not None:
        raise clash_error(harvester, clash)


def refuse_unsafe(harvester: Harvester, arm: ArmParams, trajectory: JointTrajectory, q: np.ndarray,
                  qd: np.ndarray) -> None:
    """Raise GoalError when the reference is unsafe for the arm at ``q (3,)``, moving at ``qd``.

    Unsafe: it comes near the other arm (on a robot of two), goes into a table top, or needs more
    effort than the controller may command.
    """
    controller = harvester.sim.controller
    reference = harvester.guard.reference(trajectory, q, qd)
    refuse_clash(harvester, *reference[:2])
    finding = harvester.guard.check_reference(*reference)
    if isinstance(finding, TableContact):
        raise GoalError(INVALID_GOAL, (
            f'the arm would hit the table top at {finding.time:.3f} s (joints '
            f'{np.round(finding.positions, 4).tolist()}, {finding.distance:+.4f} m from it; '
            f'controller.table_clearance {controller.table_clearance:g} m): keep the funnel '
            f'below table_top_z {harvester.world.table_top_z:g} m'))
    if finding is not None:   # an Overload
        unit = 'N' if finding.joint == 0 else 'N m'
        raise GoalError(INVALID_GOAL, (
            f'following it needs {abs(finding.effort):.4g} {unit} on joint '
            f'{arm.joint_names[finding.joint]!r} at {finding.time:.3f} s, above '
            f'controller.reference_effort {controller.reference_effort:g} x its effort limit '
            f'({finding.allowed:.4g} {unit}; the rest is kept for tracking): slow it down or '
            f'smooth it'))


def check_reference(harvester: Harvester, arm: ArmParams, trajectory: JointTrajectory) -> None:
    """Return what :meth:`TrajectoryExecutor.judge` checks of a trajectory starting now.

    This is for callers that hold arrays rather than a message (the in-process evaluation): the
    joint and speed limits of the controller's reference from the arm's state, table tops and
    efforts.

    Raises
    ------
    GoalError
        With the result's error code and the reason, as the node would refuse the goal.
    """
    q, qd = harvester.world.joint_state()
    check_limits(trajectory.positions, trajectory.velocities, arm)
    check_speeds(trajectory.times, trajectory.positions, trajectory.velocities, arm, q, qd)
    refuse_unsafe(harvester, arm, trajectory, q, qd)


@dataclass(frozen=True)
class GoalLimits:
    """The controller's settings a goal is judged with (the node's parameters).

    Attributes
    ----------
    defaults : Tolerances
        Path and goal tolerances of a goal that gives none, and ``goal_time``.
    start_tolerance : float
        Largest jump (m, rad) a first point at time 0 may ask of a joint.
    max_duration : float
        Longest trajectory accepted (s).
    max_points : int
        Most points of a trajectory accepted.
    """

    defaults: Tolerances = Tolerances()
    start_tolerance: float = 0.05
    max_duration: float = 300.0
    max_points: int = 5000


@dataclass(frozen=True)
class Accepted:
    """A goal that passed :meth:`TrajectoryExecutor.judge`.

    It holds the parsed message, the controller's trajectory of it and the resolved tolerances.
    """

    parsed: ParsedTrajectory
    trajectory: JointTrajectory
    tolerances: Tolerances


@dataclass(frozen=True)
class Ending:
    """How an execution ended.

    It holds the result's ``code`` (control_msgs) and ``text``, and ``state`` (:data:`SUCCEEDED`,
    :data:`ABORTED` or :data:`CANCELED`).
    """

    code: int
    text: str
    state: str


@dataclass
class Execution:
    """A trajectory being executed: an action goal or a message of the topic.

    For an action goal (``action``) the goal tolerance is judged. ``owner`` is the caller's (the
    node's goal handle); times are on the executor's clock.
    """

    label: str
    trajectory: JointTrajectory
    tolerances: Tolerances
    start_at: float
    action: bool = True
    owner: Any = None
    started: bool = False
    picking: bool = False           # a pick of the Harvester decides the goal (scene loaded)
    start_steps: int = 0
    end: float = 0.0                # trajectory end, s from the start
    canceled: bool = False          # cancel accepted: the arm holds, the goal ends canceled
    note: str = ''                  # what the pick came to, when it cut nothing
    next_feedback: float = 0.0
    ending: Ending | None = None

    @property
    def check_path(self) -> bool:
        return any(t > 0 for t in self.tolerances.path_position + self.tolerances.path_velocity)

    def feedback_due(self, now: float, rate: float) -> bool:
        """Whether feedback is due at ``now`` at ``rate`` per second.

        When it is, the next one is scheduled. Feedback is never due before the start, nor at a
        ``rate`` of 0.
        """
        if not self.started or rate <= 0 or now < self.next_feedback - 1e-9:
            return False
        self.next_feedback = max(self.next_feedback + 1.0 / rate, now)
        return True


def _ignore(*_: object) -> None:
    return None


class TrajectoryExecutor:
    """Judges, starts, steps and ends the trajectories the harvester executes, one at a time.

    Parameters
    ----------
    harvester : Harvester
        The simulated harvester; :meth:`step` steps it.
    arm : ArmParams
        Joint names and limits every goal is checked against (config/planner.yaml).
    limits : GoalLimits
        The settings goals are judged with; may be replaced while running.
    clock : callable
        The controller's clock (s), that of header stamps; default the world's time.
    on_end : callable, optional
        Called with each :class:`Execution` that ends (its ``ending`` set).
    on_report : callable, optional
        Called with the :class:`PickResult` of each pick that ends.
    logger : optional
        With ``info`` and ``warning`` methods (an rclpy or a logging logger); default silent.
    """

    def __init__(self, harvester: Harvester, arm: ArmParams, limits: GoalLimits | None = None,
                 clock: Callable[[], float] | None = None,
                 on_end: Callable[[Execution], None] = _ignore,
                 on_report: Callable[[PickResult], None] = _ignore, logger: Any = None) -> None:
        self.harvester, self.arm = harvester, arm
        self.limits = GoalLimits() if limits is None else limits
        self.clock = clock or (lambda: harvester.world.time)
        self.on_end, self.on_report = on_end, on_report
        self.logger = logger
        self.execution: Execution | None = None
        self._reported: PickResult | None = None

    # -- judging ---------------------------------------------------------------------------------
    def judge(self, message: Any, goal: Any = None) -> Accepted:
        """Judge a trajectory_msgs/JointTrajectory against the arm and the world.

        It is judged against the arm's limits, its state, the table tops and the efforts. ``goal``
        is the FollowJointTrajectory goal it comes with, whose tolerances it gets; None means a
        topic message, judged with the default path tolerance only.

        Raises
        ------
        GoalError
            With the result's error code and the reason.
        """
        harvester, limits = self.harvester, self.limits
        q, qd = harvester.world.joint_state()
        parsed = parse_trajectory(message, self.arm, now=self.clock(), current=q,
                                  current_velocity=qd, start_tolerance=limits.start_tolerance,
                                  max_duration=limits.max_duration, max_points=limits.max_points)
        trajectory = JointTrajectory(parsed.times, parsed.positions, parsed.velocities)
        refuse_unsafe(harvester, self.arm, trajectory, q, qd)
        if goal is None:
            tolerances = Tolerances(path_position=limits.defaults.path_position)
        else:
            tolerances = resolve_tolerances(goal, self.arm, limits.defaults)
        return Accepted(parsed, trajectory, tolerances)

    # -- running ---------------------------------------------------------------------------------
    def begin(self, accepted: Accepted, label: str, action: bool = True,
              owner: Any = None) -> Execution:
        """Execute ``accepted`` (now, or after its start delay), preempting what runs.

        What runs ends aborted; a pick approaching its target goes on along the new trajectory when
        it starts now, else it ends (reported) and the arm holds.
        """
        parsed = accepted.parsed
        old, harvester = self.execution, self.harvester
        keep_pick = (old is not None and old.started and old.picking and not old.canceled
                     and harvester.busy and harvester.phase == APPROACH
                     and parsed.start_delay <= 0)
        if keep_pick:
            self._end(old, INVALID_GOAL, f'preempted by {label}', ABORTED)
        else:
            self.preempt(f'preempted by {label}')
        execution = Execution(label=label, trajectory=accepted.trajectory,
                              tolerances=accepted.tolerances,
                              start_at=self.clock() + parsed.start_delay, action=action,
                              owner=owner)
        extra = f', starting in {parsed.start_delay:.3f} s' if parsed.start_delay > 0 else ''
        extra += f', {parsed.skipped} point(s) already past skipped' if parsed.skipped else ''
        extra += ', the pick under way goes on' if keep_pick else ''
        self._log('info', f'{label}: {len(parsed.times)} points over {parsed.duration:.3f} s'
                          f'{extra}')
        if parsed.start_delay <= 0:
            try:
                self._start(execution, keep_pick)
            except Exception:
                self._stop_arm()    # no pick may go on without an execution to end it
                raise
        self.execution = execution
        return execution

    def _start(self, execution: Execution, keep_pick: bool = False) -> None:
        harvester = self.harvester
        fruits = harvester.world.fruits
        if keep_pick:
            execution.picking = True
            clipped = harvester.preempt(execution.trajectory)
        else:
            execution.picking = fruits is not None and len(fruits) > 0
            if execution.picking:
                clipped = harvester.start_pick(execution.trajectory, None)
            else:
                clipped = harvester.follow(execution.trajectory)
        if clipped:
            self._log('warning', f'{execution.label}: the interpolation overshoots the joint '
                      f'limits at {clipped} step(s): the reference is clipped there')
        execution.started = True
        execution.start_steps = harvester.world.steps
        execution.end = harvester.controller.trajectory.end_time
        execution.next_feedback = self.clock()

    def step(self) -> ControllerState:
        """One physics step of the harvester, then the execution judged after it."""
        state = self.harvester.step()
        if self.execution is not None:
            self._monitor(self.execution, state)
        return state

    def collide(self, contacts: list[tuple[str, str, str, str]]) -> str | None:
        """End the execution under way aborted if the arm touched another; the arm holds.

        ``contacts`` are those of :meth:`World.arm_contacts`; only those naming this arm count.
        Returns the reason, None when no contact names this arm.
        """
        name = self.harvester.world.name
        mine = [c for c in contacts if name in (c[0], c[2])]
        if not mine:
            return None
        arm, link, other, other_link = mine[0]
        if arm != name:
            arm, link, other, other_link = other, other_link, arm, link
        text = (f'collision with the other arm: {name} {link} touched {other} {other_link} '
                f'({len(mine)} contact point(s))')
        execution = self.execution
        if execution is not None and execution.started and not execution.canceled:
            self._stop_arm()
            self._end(execution, PATH_TOLERANCE_VIOLATED, text, ABORTED)
        return text

    def _monitor(self, execution: Execution, state: ControllerState) -> None:
        """Start, judge and end ``execution`` as joint_trajectory_controller does."""
        harvester = self.harvester
        if execution.canceled:
            return
        if not execution.started:
            if self.clock() >= execution.start_at - 1e-9:
                # judged against the other arm when it came; checked again before the arm moves,
                # against where that one is and goes now
                if harvester.others:
                    try:
                        reference = harvester.guard.reference(execution.trajectory,
                                                              *harvester.world.joint_state())
                        refuse_clash(harvester, *reference[:2])
                    except GoalError as exc:
                        self._end(execution, exc.error_code, f'not started: {exc.error_string}',
                                  ABORTED)
                        return
                self._start(execution)
            return
        if execution.picking:
            if harvester.busy:
                if harvester.phase != APPROACH:
                    return                  # the target is in the funnel: lift and cut decide
            elif self._pick_ended(execution):
                return
        elapsed = (harvester.world.steps - execution.start_steps) * harvester.world.time_step
        tolerances, names = execution.tolerances, self.arm.joint_names
        if elapsed < execution.end - 1e-9:
            if execution.check_path:
                text = violation(state.error_positions, state.error_velocities,
                                 tolerances.path_position, tolerances.path_velocity, names)
                if text is not None:
                    self._stop_arm()
                    self._end(execution, PATH_TOLERANCE_VIOLATED, f'path tolerance violated '
                              f'{elapsed:.3f} s into the trajectory: {text}', ABORTED)
            return
        if not execution.action:   # the topic: no goal tolerance, done when the pick is
            if not execution.picking:
                self._end(execution, SUCCESSFUL, execution.note or 'trajectory completed',
                          SUCCEEDED)
            return
        text = violation(state.error_positions, state.error_velocities, tolerances.goal_position,
                         tolerances.goal_velocity, names)
        if text is None:
            if not execution.picking:
                done = 'trajectory completed within the goal tolerance'
                self._end(execution, SUCCESSFUL,
                          f'{done}; {execution.note}' if execution.note else done, SUCCEEDED)
        elif elapsed > execution.end + tolerances.goal_time + 1e-9:
            self._stop_arm()
            self._end(execution, GOAL_TOLERANCE_VIOLATED, f'goal tolerance violated '
                      f'{elapsed - execution.end:.3f} s after the trajectory\'s end '
                      f'(goal_time_tolerance {tolerances.goal_time:g} s): {text}', ABORTED)

    def _pick_ended(self, execution: Execution) -> bool:
        """Report the end of the pick ``execution`` drove.

        Whether that ended the execution (a swallowed target), else what it came to is noted and
        the tolerances judge.
        """
        harvester = self.harvester
        result = harvester.result
        self._report(result)
        execution.picking = False
        if result.outcome == 'cut':
            self._end(execution, SUCCESSFUL, (
                f'picked {result.target_id!r}: swallowed '
                f'{result.detect_time - result.start_time:.3f} s into the trajectory, lifted '
                f'{harvester.sim.funnel.cut_lift * 100:g} cm and cut; '
                f'{harvester.world.punnet_count} fruit(s) in the punnet'), SUCCEEDED)
            return True
        if result.outcome == 'escaped':
            self._end(execution, SUCCESSFUL, (
                f'no fruit cut: {result.target_id!r} was swallowed, but out of the funnel at the '
                f'cut (the arm left the trajectory for the cut lift)'), SUCCEEDED)
            return True
        execution.note = ('no fruit cut: no ripe fruit entered the funnel'
                          if result.target_id is None
                          else f'no fruit cut: {result.target_id!r} never stayed in the funnel')
        return False

    # -- stopping --------------------------------------------------------------------------------
    def cancel(self, execution: Execution) -> None:
        """Cancel accepted: hold the arm now (a pick under way ends, reported).

        The execution ends canceled at :meth:`conclude_cancel` (once the goal can be canceled).
        """
        self._stop_arm()
        execution.canceled = True

    def conclude_cancel(self) -> None:
        """End the canceled execution: where the arm holds."""
        execution = self.execution
        if execution is not None and execution.canceled:
            q = np.round(self.harvester.world.joint_state()[0], 4).tolist()
            self._end(execution, SUCCESSFUL, f'canceled: the arm holds {q}', CANCELED)

    def preempt(self, reason: str) -> None:
        """End what runs and hold the arm; a pick under way ends, reported.

        What runs is aborted with ``reason``, or canceled when a cancel was accepted.
        """
        execution = self.execution
        if execution is None:
            return
        self._stop_arm()
        if execution.canceled:
            self._end(execution, SUCCESSFUL, 'canceled', CANCELED)
        else:
            self._end(execution, INVALID_GOAL, reason, ABORTED)

    def abandon(self, reason: str) -> None:
        """After an unexpected error: abort what runs, hold the arm."""
        try:
            self.preempt(reason)
        except Exception:  # noqa: BLE001 - last resort: drop it
            self.execution = None

    def _stop_arm(self) -> None:
        """End a pick under way (reported) and hold the arm where it is."""
        result = self.harvester.abort()
        self.harvester.controller.hold()
        if result is not None:
            self._report(result)

    def _report(self, result: PickResult | None) -> None:
        if result is None or result is self._reported:
            return
        self._reported = result
        self.on_report(result)

    def _end(self, execution: Execution, code: int, text: str, state: str) -> None:
        if self.execution is execution:
            self.execution = None
        execution.ending = Ending(code, text, state)
        line = f'{execution.label} {state} ({ERROR_NAMES.get(code, code)}): {text}'
        if code == SUCCESSFUL and state == SUCCEEDED:
            self._log('info', line)
        else:
            self._log('warning', line)
        self.on_end(execution)

    def _log(self, level: str, line: str) -> None:
        if self.logger is None:
            return
        if level == 'info':     # rclpy's loggers refuse two severities from one line of code
            self.logger.info(line)
        else:
            self.logger.warning(line)


def step_arms(executors: list['TrajectoryExecutor'],
              world) -> tuple[list[ControllerState], list[str]]:
    """One physics step of a world of several arms, each executing through its own executor.

    The step runs every arm's control, the physics once, then each arm's sensors and pick, its
    contacts with another arm (which abort its goal: :meth:`TrajectoryExecutor.collide`) and its
    execution. Returns the controller states and the collisions' texts.
    """
    states = [executor.harvester.controller.step() for executor in executors]
    world.step()
    contacts = world.arm_contacts() if len(executors) > 1 else []
    collisions = []
    for executor, state in zip(executors, states):
        executor.harvester.observe(state)
        if contacts:
            text = executor.collide(contacts)
            if text is not None:
                collisions.append(text)
        if executor.execution is not None:
            executor._monitor(executor.execution, state)
    return states, collisions
