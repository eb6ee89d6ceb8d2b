"""Faults, each bounded in time.

They are the simulation SIGKILLed during a goal; the planner SIGKILLed during a goal and restarted;
``~/reset`` during goals; two demos on two ROS domains side by side; a simulation far slower than
real time (not to be taken for a dead one).
"""

from __future__ import annotations

import re
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from iprompt_ros.graph import Harness, free_domain, node_env, spin_until, start
from iprompt_ros.testing.messages import to_seconds
from iprompt_ros.testing.system import System

#: Fault (a): the planner must notice a dead controller within this long (s).
NOTICE_WITHIN = 2.0


@dataclass
class FaultResult:
    name: str
    checks: list[tuple[str, bool]] = field(default_factory=list)
    figures: dict[str, object] = field(default_factory=dict)
    seconds: float = 0.0

    def check(self, what: str, ok: bool) -> bool:
        self.checks.append((what, bool(ok)))
        return bool(ok)

    @property
    def passed(self) -> bool:
        return bool(self.checks) and all(ok for _, ok in self.checks)

    def failures(self) -> list[str]:
        return [what for what, ok in self.checks if not ok]

    def summary(self) -> str:
        figures = ', '.join(f'{k} {v}' for k, v in self.figures.items())
        state = 'pass' if self.passed else 'FAIL: ' + '; '.join(self.failures())
        return f'{self.name}: {state} ({self.seconds:.1f} s{"; " + figures if figures else ""})'


@contextmanager
def timed(result: FaultResult) -> Iterator[FaultResult]:
    began = time.monotonic()
    try:
        yield result
    finally:
        result.seconds = time.monotonic() - began


#: A failed-pick line of planner_node's log: ``pick of <target>: <ERROR_NAME or reason> ...``.
PICK_FAILED = re.compile(r'pick of (\S+): (?!SUCCESSFUL)(.*)')


def picking(h: Harness, result: FaultResult, scene: str) -> System | None:
    """Return the system at real time on ``scene`` with a pick under way.

    ``pick_next`` must be accepted, which ``result`` checks; returns None when the planner refused
    it.
    """
    system = System(h, scene=scene, real_time_factor=1.0)
    system.wait_ready()
    return (
        system if result.check('pick_next accepted', system.pick_next().success) else None
    )


def sim_killed(h: Harness) -> FaultResult:
    """Run fault (a), SIGKILL the simulation during a goal.

    The planner notices within NOTICE_WITHIN s, says why, and picks again through a new simulation.
    """
    with timed(FaultResult('simulation SIGKILLed during a goal')) as result:
        system = picking(h, result, 'c_iv')
        if system is None:
            return result
        h.spin_for(0.5)
        mark = len(system.planner.text())
        system.sim.kill()
        killed = time.monotonic()
        noticed = h.spin_until(
            lambda: PICK_FAILED.search(system.planner.text()[mark:]) is not None,
            NOTICE_WITHIN + 1.0,
        )
        delay = time.monotonic() - killed
        line = PICK_FAILED.search(system.planner.text()[mark:])
        result.figures['noticed after'] = (
            f'{delay:.2f} s' if noticed else f'not within {delay:.0f} s'
        )
        result.figures['planner said'] = repr(line.group(0)[:120]) if line else None
        result.check(f'the planner reports the pick failed within {NOTICE_WITHIN:g} s', noticed
                     and delay <= NOTICE_WITHIN)
        result.check('the planner is alive', system.planner.alive())
        planned = len(system.plan_reports)
        system.start_sim()
        result.check(
            'plans resume with the new simulation', system.wait_planning(15.0, after=planned)
        )
        # The first goal may still go to the dead server (its endpoints stay known to DDS until
        # their lease, 20 s, runs out): the planner then fails that pick after its feedback
        # timeout; a later one works.
        reports, attempts, picked = len(system.pick_reports), 0, False
        while attempts < 3 and not picked:
            attempts += 1
            mark = len(system.planner.text())
            answer = system.pick_next()
            if not answer.success:
                h.spin_for(1.0)
                continue
            picked = (
                h.spin_until(
                    lambda: len(system.pick_reports) > reports
                    or PICK_FAILED.search(system.planner.text()[mark:]) is not None,
                    30.0,
                )
                and len(system.pick_reports) > reports
            )
        result.figures['pick_next tries after the restart'] = attempts
        result.check('a later pick_next works: the new simulation reports the pick', picked)
    return result


#: A simulation this much slower than real time publishes feedback less than once per
#: feedback_timeout.
SLOW_FACTOR = 0.02


def slow_simulation(h: Harness, seconds: float = 8.0) -> FaultResult:
    """(e) Not a fault: a simulation at SLOW_FACTOR x real time.

    Its feedback (20 per simulated second) arrives every 2.5 wall s, against a feedback timeout of
    1 s. The planner must not take it for a dead controller; the pick ends reported once the
    simulation speeds up again.
    """
    with timed(FaultResult(f'simulation at {SLOW_FACTOR:g} x real time during a goal')) as result:
        system = System(h, scene='c_iv', real_time_factor=1.0)
        system.wait_ready()
        answer = h.set_parameter('harvester_sim_node', 'real_time_factor', SLOW_FACTOR)
        if not result.check('real_time_factor lowered', answer is not None and answer.successful):
            return result
        h.spin_for(1.0)
        mark, reports = len(system.planner.text()), len(system.pick_reports)
        if not result.check('pick_next accepted', system.pick_next().success):
            return result
        h.spin_for(seconds)
        line = PICK_FAILED.search(system.planner.text()[mark:])
        result.figures['planner said'] = repr(line.group(0)[:120]) if line else None
        result.check(
            f'no pick failed in {seconds:g} wall s of a slow but live simulation', line is None
        )
        h.set_parameter('harvester_sim_node', 'real_time_factor', 0.0)
        result.check('the pick is reported once the simulation is fast again',
                     system.wait_pick_report(reports + 1, 30.0) is not None)
    return result


#: Fault (b)'s check that planner_node gets wrong when its first detections arrive before the first
#: joint state.
FIRST_PLAN_AT_THE_ARM = 'its first plan starts at FK of the current joints'


def planner_killed(h: Harness) -> FaultResult:
    """(b) SIGKILL the planner during a goal.

    The controller finishes the goal and holds without drifting; a restarted planner plans from
    where the arm is.
    """
    from iprompt_ros.config.params import PlannerParams
    from iprompt_ros.planning.kinematics import ScaraKinematics

    with timed(FaultResult('planner SIGKILLed during a goal')) as result:
        system = picking(h, result, 'c_iii')
        if system is None:
            return result
        h.spin_for(0.6)
        system.planner.kill()
        report = system.wait_pick_report(1, 20.0)
        if not result.check(
            'the controller ends the goal and reports the pick', report is not None
        ):
            return result
        result.figures['outcome'] = report.outcome
        result.check('the goal was not aborted for the lost client', report.outcome != 'aborted')
        h.spin_for(0.3)                      # the cut's last motion
        held = system.position()
        start = len(system.joints)
        h.spin_for(HOLD_SECONDS)
        rows = system.joints[start:]
        drift = (
            np.max(np.abs(np.array([q for _, q, _, _ in rows]) - held), axis=0)
            if rows
            else np.full(3, np.inf)
        )
        speed = (
            np.max(np.abs(np.array([v for _, _, v, _ in rows])), axis=0)
            if rows
            else np.full(3, np.inf)
        )
        result.figures['drift over hold'] = np.round(drift, 7).tolist()
        result.check(
            f'{len(rows)} joint states over {HOLD_SECONDS:g} s stay within {DRIFT_TOLERANCE} of '
            'the held '
            f'position',
            len(rows) > 10 and np.all(drift <= DRIFT_TOLERANCE),
        )
        result.check('the arm is at rest', np.all(speed <= 1e-3))
        planned = len(system.plan_reports)
        system.start_planner()
        if not result.check(
            'the restarted planner plans', system.wait_planning(30.0, after=planned)
        ):
            return result
        first = system.plan_reports[planned].start
        now = system.position()
        expected = ScaraKinematics(PlannerParams.default().arm).forward(now)[0]
        start_point = np.array([first.x, first.y, first.z])
        gap = float(np.linalg.norm(start_point - expected))
        result.figures['first plan start - FK(joints)'] = f'{gap * 1e3:.3f} mm'
        result.check(FIRST_PLAN_AT_THE_ARM, gap <= 1e-4)
    return result


#: Fault (b): joint positions while holding may move this much (m, rad). Holding is a constant
#: reference under computed torque with gravity compensation: the only disturbance is the stems'
#: springs against the funnel, which move the arm by micrometres (measured: below 1e-5); 1 mm / 1
#: mrad is well clear of that and far below any real drift (a dropped hold sags the z joint by
#: centimetres within a second).
DRIFT_TOLERANCE = 1e-3
HOLD_SECONDS = 3.0


def reset_mid_run(h: Harness, delays: tuple[float, ...] = (0.3, 1.1, 1.5)) -> FaultResult:
    """(c) ~/reset while goals run (approach, the passage or push, the final rise).

    Nothing crashes, the goal ends reported, plans and picks resume; /clock never goes back. The
    delays fall within C_IV's pick, which the time-optimal timing brought to about 1.5 s of motion
    (2.2 s with the uniform timing).
    """
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    with timed(FaultResult('~/reset during goals')) as result:
        clock: list[float] = []
        h.node.create_subscription(Clock, '/clock', lambda m: clock.append(to_seconds(m.clock)),
                                   QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        system = System(h, scene='c_iv', real_time_factor=1.0)
        system.wait_ready()
        outcomes = []
        for delay in delays:
            reports = len(system.pick_reports)
            if not result.check(
                f'pick_next accepted (reset after {delay:g} s)',
                system.pick_next().success,
            ):
                break
            h.spin_for(delay)
            mark = len(system.planner.text())
            answer = system.reset()
            result.check(f'~/reset answers after {delay:g} s', answer.success)
            report = system.wait_pick_report(reports + 1, 10.0)
            outcomes.append(report.outcome if report else None)
            result.check(
                f'the pick under way is reported (reset after {delay:g} s)', report is not None
            )
            result.check('the planner learns the pick ended', h.spin_until(
                lambda: 'pick of ' in system.planner.text()[mark:], 5.0))
            result.check('plans resume after the reset', system.wait_planning(10.0))
            result.check('both nodes alive', system.sim.alive() and system.planner.alive())
        reports = len(system.pick_reports)
        answer = system.pick_next()
        if result.check('a pick after the resets is accepted', answer.success):
            report = system.wait_pick_report(reports + 1, 30.0)
            result.check('... and reported', report is not None)
            outcomes.append(report.outcome if report else None)
        result.figures['outcomes'] = outcomes
        result.check(
            '/clock never goes back',
            len(clock) > 10 and all(b >= a for a, b in zip(clock, clock[1:])),
        )
    return result


def two_demos(workdir: Path, domain: int | None = None, context=None) -> FaultResult:
    """(d) ``iprompt-demo --scenes c_iv --no-record`` twice at once on two domains.

    Both succeed and a probe on the first domain sees one of each node only.
    """
    with timed(FaultResult('two demos on two ROS domains')) as result:
        first = free_domain() if domain is None else domain
        domains = (first, free_domain(exclude=(first,)))
        demos = []
        for d in domains:
            cwd = Path(workdir) / f'demo_domain_{d}'
            cwd.mkdir(parents=True, exist_ok=True)
            log = cwd / 'demo.log'
            # at real time (a pick then lasts 2.4 s), two picks, so that the probe has time to
            # look at the graph: with one pick, a CI run's demo was over (8.3 s) before the
            # probe's discovery had seen its planner_node
            demos.append(start(f'demo on domain {d}', [
                sys.executable, '-m', 'iprompt_ros.cli.demo', '--scenes', 'c_iv,fig7b',
                '--no-record', '--real-time-factor', '1'], log, node_env(d), cwd))
        seen: dict[str, int] = {}
        probe = Harness(Path(workdir) / 'probe', domain=first, context=context)

        def look() -> None:
            probe.spin_for(0.1)
            names = [name for name, _ in probe.node.get_node_names_and_namespaces()]
            for name in set(names):
                seen[name] = max(seen.get(name, 0), names.count(name))
            clock_publishers = probe.node.count_publishers('/clock')
            seen['/clock publishers'] = max(seen.get('/clock publishers', 0), clock_publishers)

        try:
            wanted = ('harvester_sim_node', 'planner_node', 'harvester_demo')
            spin_until(None, lambda: not any(demo.alive() for demo in demos), 120.0, period=0.0,
                       between=look)
        finally:
            probe.close()
            for demo in demos:
                demo.stop(timeout=20.0)
        result.figures['domains'] = list(domains)
        result.figures['probe saw (most at once)'] = {k: v for k, v in sorted(seen.items())}
        for demo in demos:
            result.check(f'{demo.name} succeeds', demo.popen.returncode == 0
                         and '2 of 2 picks succeeded' in demo.text())
        result.check(
            'the probe saw the first demo\'s nodes', all(seen.get(n, 0) >= 1 for n in wanted)
        )
        result.check('... and never the other demo\'s', all(seen.get(n, 0) <= 1 for n in wanted)
                     and seen.get('/clock publishers', 0) == 1)
    return result
