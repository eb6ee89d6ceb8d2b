#!/usr/bin/env python3
"""Hardening: the ROS system under load, over a long soak, through faults, and against hostile inputs.

The scenarios live here; ``test/test_hardening_load.py``, ``test/test_hardening_faults.py`` and
``test/test_action_fuzz.py`` run them at CI size and assert the bounds below. Every scenario runs its nodes
as subprocesses on a ROS domain of its own with localhost discovery (:class:`Harness`), and stops them.

Scenarios
---------
load
    A separate process publishes detection pairs at 1 kHz at ``planner_node``. The planner keeps only the
    latest pair (depth-1 QoS), so the plans it publishes come from recent pairs: every pair's header stamp
    is its wall time of publishing, and the plan report's ``detections_stamp`` says which pair a plan came
    from. Figures: rate sent, plans published, drops, plan_time_s p50/p99 (plan reports), staleness of each
    plan (plan stamp - pair stamp, and how many newer pairs had been sent by then), publish -> trajectory
    receive latency p50/p99, and the planner's resident memory growth (VmRSS).
soak
    Consecutive picks, each on a seeded random cluster (:func:`iprompt_ros.clusters.random_cluster`) loaded
    into ``harvester_sim_node`` through its ``scene`` parameter and picked by ``planner_node``'s
    ``~/pick_next``: every pick reported, both nodes alive, RSS and open file descriptors flat.
faults
    The simulation SIGKILLed during a goal; the planner SIGKILLed during a goal and restarted; ``~/reset``
    during goals; two demos on two ROS domains side by side; a simulation far slower than real time (not
    to be taken for a dead one).
parameters
    Out-of-range changes through SetParameters on both nodes: refused with a reason, previous value kept.
fuzz
    Hypothesis-generated FollowJointTrajectory goals and joint_trajectory messages at a running simulation
    while joint_states (positions, velocities, efforts) are checked against the limits of
    config/planner.yaml and config/harvester_sim.yaml (:func:`arm_limits` derives the tracking overshoot
    allowed). Two of its finds, made deterministic: :func:`sub_step_kick` (a goal shorter than a physics step)
    and :func:`table_slam` (a goal into a table top).

hostile_planner
    Malformed joint states, random parameter sets within their declared ranges (set atomically) and
    ``pick_next`` storms during ``pick_all`` at planner_node (``bench/hostile_planner.py``; CI size in
    ``test/test_planner_hostile.py``).

hostile_sim
    Goals at and past the joint limits with every tolerance, hostile scene files as the simulation's
    ``scene`` parameter, damaged bags and metadata through the bag tools (``bench/hostile_sim.py``).

Usage: ``.venv/bin/python bench/hardening.py [--quick]
[--only load,soak,faults,parameters,fuzz,hostile_planner,hostile_sim]``.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import re
import signal
import struct
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

# -- bounds (the tests assert them; the bench prints against them) -------------------------------------
#: Plan latency under the 1 kHz load (s): p99 of plan_time_s, and p50 of publish -> trajectory received.
LATENCY_P99 = 0.010
#: A plan is "recent" if it is published within this long of its pair being sent (s). Checked at p99, and no
#: more than STALE_RUN plans in a row may be older: a machine shared with other jobs can stall the planner
#: for a moment (seen: 300 ms once), after which a latest-only planner's next plan is fresh again, while a
#: queue would hand out every pair of the stall, one stale plan after another (hundreds at 1 kHz).
STALENESS_MAX = 0.050
STALE_RUN = 3
#: Resident memory the planner may gain over the load run (bytes).
LOAD_RSS_GROWTH = 20 * 2 ** 20
#: Soak: resident memory either node may gain from the end of the warm-up picks to the last pick (bytes).
#: The warm-up (SOAK_WARMUP picks) fills the allocator's arenas, Fast DDS's history pools and pybullet's
#: caches; after it, allocator noise is a few MB whatever the run's length (the planner: +1.3 MB over 200
#: picks). 20 MB over the full run (200 picks) allows 100 kB per pick, less than one scene's pybullet bodies
#: and shapes or one pick's messages leaked each time. The CI run (10 picks) can only catch leaks of MBs per
#: pick; the full bench run is the one that measures the slope.
SOAK_RSS_GROWTH = 20 * 2 ** 20
#: Soak: open file descriptors either node may gain after the warm-up (nothing should open files per pick).
SOAK_FD_GROWTH = 2
SOAK_WARMUP = 3
#: Fault (a): the planner must notice a dead controller within this long (s).
NOTICE_WITHIN = 2.0

PLANNER = 'iprompt_ros.nodes.planner_node'
SIM = 'iprompt_ros.nodes.harvester_sim_node'
ACTION = '/scara_arm_controller/follow_joint_trajectory'
TOPIC = '/scara_arm_controller/joint_trajectory'


# -- processes and the probe node ----------------------------------------------------------------------
def free_domain(exclude: tuple[int, ...] = ()) -> int:
    """A ROS_DOMAIN_ID for one run: Fast DDS uses UDP ports 7400 + 250 * domain, so stay below 232."""
    rng = random.Random(os.getpid() * 7919 + time.monotonic_ns())
    while True:
        domain = rng.randint(1, 230)
        if domain not in exclude:
            return domain


def node_env(domain: int) -> dict[str, str]:
    """Environment of a node subprocess: its domain, localhost discovery, this source tree."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONPATH=os.pathsep.join([str(ROOT), env.get('PYTHONPATH', '')]).rstrip(os.pathsep),
               PYTHONUNBUFFERED='1')
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)   # the venv python sets its libraries up itself
    return env


def node_argv(module: str, **parameters) -> list[str]:
    """``python -m <module> --ros-args -p name:=value ...`` (dots in names as ``__``: ``sip__pushing``)."""
    argv = [sys.executable, '-m', module]
    if parameters:
        argv.append('--ros-args')
        for name, value in parameters.items():
            text = str(value).lower() if isinstance(value, bool) else (str(value) if value != '' else "''")
            argv += ['-p', f'{name.replace("__", ".")}:={text}']
    return argv


@dataclass
class Process:
    """A node (or helper) subprocess in a session of its own; output in ``log``."""

    name: str
    popen: subprocess.Popen
    log: Path

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def text(self) -> str:
        return self.log.read_text(errors='replace') if self.log.exists() else ''

    def kill(self, sig: int = signal.SIGKILL) -> None:
        if self.alive():
            os.killpg(self.popen.pid, sig)

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGINT (a clean shutdown), then SIGKILL after ``timeout``; the exit code."""
        if self.alive():
            os.killpg(self.popen.pid, signal.SIGINT)
        try:
            return self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            return self.popen.wait(timeout=5)


def rss_bytes(pid: int) -> int:
    """Resident memory of ``pid`` (VmRSS of /proc/<pid>/status)."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) * 1024
    raise ValueError(f'no VmRSS for {pid}')


def fd_count(pid: int) -> int:
    """Open file descriptors of ``pid`` (entries of /proc/<pid>/fd)."""
    return len(os.listdir(f'/proc/{pid}/fd'))


class Harness:
    """One ROS domain (localhost discovery), the processes started on it, and a probe node in this process.

    Parameters
    ----------
    workdir : Path
        Logs and generated files go here.
    domain : int, optional
        ROS_DOMAIN_ID (default: a free one).
    context : rclpy.context.Context, optional
        An initialised context on ``domain`` (test/conftest.py's ``ros_context``); default: one of its own,
        shut down by :meth:`close`.
    """

    def __init__(self, workdir: Path, domain: int | None = None, context=None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.domain = free_domain() if domain is None else int(domain)
        self.env = node_env(self.domain)
        self._own_context = context is None
        if context is None:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
            context = Context()
            rclpy.init(context=context, domain_id=self.domain)
        self.context = context
        self.node = rclpy.create_node('hardening_probe', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.processes: list[Process] = []

    # processes
    def start(self, name: str, argv: list[str], env: dict[str, str] | None = None,
              cwd: Path | None = None) -> Process:
        log = self.workdir / f'{name}-{len(self.processes)}.log'
        popen = subprocess.Popen(argv, env=env or self.env, cwd=cwd or ROOT, stdout=log.open('w'),
                                 stderr=subprocess.STDOUT, start_new_session=True)
        process = Process(name, popen, log)
        self.processes.append(process)
        return process

    def close(self, echo: bool = False) -> None:
        """Stop every process (SIGINT, then SIGKILL), the probe node and an own context; ``echo``: print
        the tail of each process's log to stderr (pytest shows it when a test fails)."""
        for process in self.processes:
            if process.alive():
                os.killpg(process.pid, signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for process in self.processes:
            try:
                process.popen.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                process.kill()
                process.popen.wait(timeout=5)
            if echo:
                sys.stderr.write(f'--- {process.log.name} ({" ".join(map(str, process.popen.args))}), exit '
                                 f'{process.popen.returncode}:\n' + ''.join(process.text().splitlines(True)[-30:]))
        self.executor.shutdown()
        self.node.destroy_node()
        if self._own_context:
            self.context.try_shutdown()

    def __enter__(self) -> 'Harness':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # spinning
    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return bool(condition())

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, deadline - time.monotonic())))

    def call(self, service_type, name: str, request, timeout: float = 10.0):
        """Call a service; None when it is not there or does not answer within ``timeout``."""
        client = self.node.create_client(service_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                return None
            future = client.call_async(request)
            if not self.spin_until(future.done, timeout):
                return None
            return future.result()
        finally:
            self.node.destroy_client(client)

    # parameters
    def set_parameter(self, node: str, name: str, value):
        """SetParameters on ``/<node>``: the rcl_interfaces SetParametersResult (None: no answer)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        message = Parameter(name, value=value).to_parameter_msg()
        response = self.call(SetParameters, f'/{node}/set_parameters', SetParameters.Request(parameters=[message]))
        return None if response is None else response.results[0]

    def get_parameter(self, node: str, name: str):
        """The current value of ``name`` on ``/<node>`` (python value), or None."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        response = self.call(GetParameters, f'/{node}/get_parameters', GetParameters.Request(names=[name]))
        if response is None or not response.values:
            return None
        return parameter_value_to_python(response.values[0])


@contextmanager
def harness(workdir: Path | None = None, domain: int | None = None) -> Iterator[Harness]:
    """A standalone :class:`Harness` (for the bench), in a temporary directory unless ``workdir``."""
    with tempfile.TemporaryDirectory(prefix='hardening-') as tmp:
        h = Harness(Path(workdir or tmp), domain=domain)
        try:
            yield h
        finally:
            h.close()


# -- messages ------------------------------------------------------------------------------------------
def deserialize(data: bytes, message_type):
    from rclpy.serialization import deserialize_message
    return deserialize_message(data, message_type)


def header_stamp_ns(cdr: bytes) -> int:
    """The header stamp of a serialised message that starts with a std_msgs/Header (CDR, little-endian)."""
    sec, nanosec = struct.unpack_from('<iI', cdr, 4)   # after the 4-byte encapsulation header
    return sec * 1_000_000_000 + nanosec


def stamp_ns(stamp) -> int:
    """A builtin_interfaces Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def draining_subscription(node, message_type, topic: str, qos, keep: Callable[[bytes, int], None]):
    """A raw subscription whose callback takes every message waiting, calling ``keep(cdr, received_ns)``.

    One executor pass costs far more than taking a message; draining keeps a Python receiver up with
    hundreds of messages per second.
    """
    holder = []

    def callback(data, info) -> None:
        keep(data, info['received_timestamp'])
        subscription = holder[0]
        with subscription.handle:
            while True:
                taken = subscription.handle.take_message(message_type, True)
                if taken is None:
                    return
                keep(taken[0], taken[1]['received_timestamp'])

    holder.append(node.create_subscription(message_type, topic, callback, qos, raw=True))
    return holder[0]


def to_seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def percentile(values, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else math.nan


def plannable_clusters(count: int, first_seed: int = 0):
    """``count`` seeded random clusters the planner plans from the arm's home: [(seed, Scene)]."""
    from iprompt_ros.clusters import random_cluster
    from iprompt_ros.errors import IPrompError
    from iprompt_ros.planner import IProMPPlanner

    planner = IProMPPlanner()
    out, seed = [], first_seed
    while len(out) < count:
        scene = random_cluster(seed)
        try:
            planner.plan(planner.params.arm.home_position, 'target', scene)
            out.append((seed, scene))
        except IPrompError:
            pass
        seed += 1
    return out


# == load ==============================================================================================
@dataclass
class LoadResult:
    seconds: float
    rate_asked: float
    sent: int
    rate_sent: float
    planned: int                          # distinct pairs planned (plan reports received)
    trajectories: int                     # planned_trajectory messages received
    plan_time: list[float]                # plan_time_s of every report (s)
    staleness: list[float]                # plan stamp - pair stamp (s)
    behind: list[int]                     # pairs sent after the planned one, by the time its plan came out
    latency: list[float]                  # pair sent -> its trajectory received here (s)
    rss_start: int
    rss_max: int
    rss_end: int
    planner_alive: bool

    @property
    def drop_rate(self) -> float:
        return 1.0 - self.planned / self.sent if self.sent else math.nan

    @property
    def rss_growth(self) -> int:
        return self.rss_max - self.rss_start

    @property
    def stale_run(self) -> int:
        """The most consecutive plans (in publishing order) older than STALENESS_MAX."""
        longest = run = 0
        for age in self.staleness:
            run = run + 1 if age > STALENESS_MAX else 0
            longest = max(longest, run)
        return longest

    def violations(self) -> list[str]:
        """The bounds this run broke (empty: the planner held the load)."""
        out = []
        if not self.planner_alive:
            out.append('planner_node died')
        if self.rate_sent < 0.9 * self.rate_asked:
            out.append(f'the publisher reached only {self.rate_sent:.0f} Hz')
        if self.planned < 0.1 * self.sent or not self.trajectories:
            out.append(f'only {self.planned} of {self.sent} pairs planned')
        if percentile(self.staleness, 99) > STALENESS_MAX or self.stale_run > STALE_RUN:
            out.append(f'plans from old pairs: staleness p99 {percentile(self.staleness, 99) * 1e3:.1f} ms, '
                       f'{self.stale_run} in a row older than {STALENESS_MAX * 1e3:g} ms (a queue)')
        if percentile(self.plan_time, 99) >= LATENCY_P99:
            out.append(f'plan_time p99 {percentile(self.plan_time, 99) * 1e3:.2f} ms')
        if percentile(self.latency, 50) >= LATENCY_P99:
            out.append(f'pair -> trajectory p50 {percentile(self.latency, 50) * 1e3:.2f} ms')
        if self.rss_growth >= LOAD_RSS_GROWTH:
            out.append(f'RSS grew {self.rss_growth / 2 ** 20:.1f} MB')
        return out

    def summary(self) -> str:
        ms = lambda v: f'{v * 1e3:.2f}'  # noqa: E731
        return (f'{self.sent} pairs in {self.seconds:g} s ({self.rate_sent:.0f} Hz of {self.rate_asked:g} asked); '
                f'{self.planned} planned, {self.drop_rate:.1%} dropped (superseded by newer pairs); '
                f'plan_time p50 {ms(percentile(self.plan_time, 50))} ms p99 {ms(percentile(self.plan_time, 99))} '
                f'ms; pair -> trajectory received p50 {ms(percentile(self.latency, 50))} ms p99 '
                f'{ms(percentile(self.latency, 99))} ms; staleness p99 {ms(percentile(self.staleness, 99))} ms '
                f'max {ms(max(self.staleness, default=math.nan))} ms ({self.stale_run} in a row over {STALENESS_MAX * 1e3:g} ms), '
                f'newer pairs waiting p99 '
                f'{percentile(self.behind, 99):.0f} max {max(self.behind, default=0)}; planner RSS '
                f'{self.rss_start / 2 ** 20:.1f} -> max {self.rss_max / 2 ** 20:.1f} MB '
                f'(+{self.rss_growth / 2 ** 20:.1f} MB)')


def load_pairs(count: int = 16):
    """Detection pairs of ``count`` plannable random clusters (PoseArrays, stamps set when sent)."""
    from iprompt_ros.ros.conversions import pose_arrays_from_scene
    return [pose_arrays_from_scene(scene) for _, scene in plannable_clusters(count, first_seed=1000)]


def publish_load(seconds: float, rate: float, out: Path) -> int:
    """The load publisher (a process of its own): pairs at ``rate`` for ``seconds``; stamps to ``out``.

    Each pair's header stamp is the wall time (ns) it was published at; ripe and unripe share it.
    """
    import rclpy
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node('load_publisher')
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    ripe_pub = node.create_publisher(PoseArray, 'fruits/ripe', qos)
    unripe_pub = node.create_publisher(PoseArray, 'fruits/unripe', qos)
    pairs = load_pairs()
    deadline = time.monotonic() + 30.0
    while (ripe_pub.get_subscription_count() < 1 or unripe_pub.get_subscription_count() < 1) \
            and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.2)                   # let the reliable endpoints finish matching both ways
    count = int(round(seconds * rate))
    stamps = np.zeros(count, dtype=np.int64)
    start = time.monotonic()
    for i in range(count):
        delay = start + i / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        ns = time.time_ns()
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        ripe, unripe = pairs[i % len(pairs)]
        ripe.header.stamp = unripe.header.stamp = stamp
        ripe_pub.publish(ripe)
        unripe_pub.publish(unripe)
        stamps[i] = ns
    elapsed = time.monotonic() - start
    np.save(out, stamps)
    print(f'sent {count} pairs in {elapsed:.3f} s', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def load(h: Harness, seconds: float = 10.0, rate: float = 1000.0) -> LoadResult:
    """1 kHz detection pairs at a planner_node subprocess for ``seconds``: see the module docstring."""
    from iprompt_msgs.msg import PlanReport
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import JointTrajectory

    planner = h.start('planner_node', node_argv(PLANNER))
    reports: list[tuple[int, bytes]] = []
    trajectories: list[tuple[int, int]] = []
    deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    # Raw, and every wake-up drains what has arrived: this process must not be what delays the figures.
    # Receive times are the middleware's (message info ``received_timestamp``, system clock, ns).
    report_sub = draining_subscription(h.node, PlanReport, '/planner_node/plan_report', deep,
                                       lambda data, received: reports.append((received, data)))
    trajectory_sub = draining_subscription(
        h.node, JointTrajectory, '/planned_trajectory', latched,
        lambda data, received: trajectories.append((received, header_stamp_ns(data))))
    try:
        if not h.spin_until(lambda: h.node.count_publishers('/planner_node/plan_report') > 0
                            and h.node.count_subscribers('/fruits/unripe') > 0, 30.0):
            raise RuntimeError(f'planner_node did not come up (see {planner.log})')
        h.spin_for(1.0)
        rss_start = rss_bytes(planner.pid)
        rss = [rss_start]
        out = h.workdir / 'load_stamps.npy'
        publisher = h.start('load_publisher', [sys.executable, str(Path(__file__).resolve()), '--publish-load',
                                               str(seconds), '--rate', str(rate), '--out', str(out)])
        next_sample = time.monotonic()
        deadline = time.monotonic() + seconds + 60.0
        while publisher.alive() and time.monotonic() < deadline:
            h.executor.spin_once(timeout_sec=0.005)
            if time.monotonic() >= next_sample and planner.alive():
                rss.append(rss_bytes(planner.pid))
                next_sample += 0.2
        h.spin_for(0.5)                               # the last plans
        alive = planner.alive()
        if alive:
            rss.append(rss_bytes(planner.pid))
        if publisher.alive() or not out.exists():
            raise RuntimeError(f'the load publisher did not finish (see {publisher.log})')
        stamps = np.load(out)
        elapsed = float(re.search(r'in ([0-9.]+) s', publisher.text()).group(1))
    finally:
        h.node.destroy_subscription(report_sub)
        h.node.destroy_subscription(trajectory_sub)

    plan_time, staleness, behind, pairs_planned = [], [], [], set()
    pair_of_plan: dict[int, int] = {}
    sent = set(int(stamp) for stamp in stamps)
    for _, data in reports:
        report = deserialize(data, PlanReport)
        pair = stamp_ns(report.detections_stamp)
        if pair not in sent:
            continue          # not this run's pair: only a participant that is not ours could have sent it
        plan_stamp = stamp_ns(report.header.stamp)
        pairs_planned.add(pair)
        pair_of_plan[plan_stamp] = pair
        plan_time.append(report.plan_time)
        staleness.append((plan_stamp - pair) * 1e-9)
        behind.append(int(np.searchsorted(stamps, plan_stamp, 'right') - np.searchsorted(stamps, pair, 'right')))
    latency = [(received - pair_of_plan[stamp]) * 1e-9 for received, stamp in trajectories if stamp in pair_of_plan]
    return LoadResult(seconds=seconds, rate_asked=rate, sent=len(stamps), rate_sent=len(stamps) / elapsed,
                      planned=len(pairs_planned), trajectories=len(trajectories), plan_time=plan_time,
                      staleness=staleness, behind=behind, latency=latency, rss_start=rss_start,
                      rss_max=max(rss), rss_end=rss[-1], planner_alive=alive)


# == the system: simulation + planner ===================================================================
class System:
    """``harvester_sim_node`` and ``planner_node`` (on the simulation's clock) on ``h``, watched by the probe.

    The probe keeps every plan report, pick report and joint state (with this process's monotonic receive
    time) and the latest ripe detections.
    """

    def __init__(self, h: Harness, scene: str = 'c_iv', real_time_factor: float = 0.0,
                 sim_parameters: dict | None = None, planner_parameters: dict | None = None) -> None:
        from geometry_msgs.msg import PoseArray
        from iprompt_msgs.msg import PickReport, PlanReport
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        self.h = h
        self.sim_parameters = dict(scene=scene, real_time_factor=real_time_factor, **(sim_parameters or {}))
        self.planner_parameters = dict(use_sim_time=True, **(planner_parameters or {}))
        self.plan_reports: list = []
        self.pick_reports: list = []
        self.joints: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []
        self.ripe = None
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node = h.node
        node.create_subscription(PlanReport, '/planner_node/plan_report', self.plan_reports.append, deep)
        node.create_subscription(PickReport, '/harvester_sim_node/pick_report', self.pick_reports.append,
                                 latched)
        node.create_subscription(JointState, '/joint_states', self._on_joints, deep)
        node.create_subscription(PoseArray, '/fruits/ripe', lambda m: setattr(self, 'ripe', m), deep)
        self._pick_next = node.create_client(Trigger, '/planner_node/pick_next')
        self._reset = node.create_client(Trigger, '/harvester_sim_node/reset')
        self.sim = self.start_sim()
        self.planner = self.start_planner()

    def _on_joints(self, message) -> None:
        self.joints.append((time.monotonic(), np.array(message.position), np.array(message.velocity),
                            np.array(message.effort)))
        if len(self.joints) > 200_000:
            del self.joints[:100_000]

    def start_sim(self) -> Process:
        self.sim = self.h.start('harvester_sim_node', node_argv(SIM, **self.sim_parameters))
        return self.sim

    def start_planner(self) -> Process:
        self.planner = self.h.start('planner_node', node_argv(PLANNER, **self.planner_parameters))
        return self.planner

    def wait_planning(self, timeout: float = 30.0, after: int | None = None) -> bool:
        """Until the planner has published a plan report (after the first ``after`` ones)."""
        count = len(self.plan_reports) if after is None else after
        return self.h.spin_until(lambda: len(self.plan_reports) > count, timeout)

    def wait_ready(self, timeout: float = 30.0) -> None:
        if not (self.wait_planning(timeout) and self._pick_next.wait_for_service(timeout_sec=timeout)):
            raise RuntimeError(f'the system did not come up (see {self.sim.log}, {self.planner.log})')

    def _trigger(self, client, timeout: float) -> tuple[bool, str] | None:
        from std_srvs.srv import Trigger
        if not client.wait_for_service(timeout_sec=timeout):
            return None
        future = client.call_async(Trigger.Request())
        if not self.h.spin_until(future.done, timeout):
            return None
        return future.result().success, future.result().message

    def pick_next(self, timeout: float = 10.0) -> tuple[bool, str] | None:
        """~/pick_next: (success, message), None when the planner does not answer."""
        return self._trigger(self._pick_next, timeout)

    def reset(self, timeout: float = 10.0) -> tuple[bool, str] | None:
        """The simulation's ~/reset: (success, message), None when it does not answer."""
        return self._trigger(self._reset, timeout)

    def wait_pick_report(self, count: int, timeout: float = 30.0):
        """Pick report number ``count`` (1-based, an iprompt_msgs/PickReport), once it has arrived."""
        if not self.h.spin_until(lambda: len(self.pick_reports) >= count, timeout):
            return None
        return self.pick_reports[count - 1]

    def position(self, timeout: float = 5.0) -> np.ndarray:
        """The arm's latest joint positions (waits for a fresh joint state)."""
        count = len(self.joints)
        if not self.h.spin_until(lambda: len(self.joints) > count, timeout):
            raise RuntimeError('no joint_states')
        return self.joints[-1][1]

    def wait_for_scene(self, scene, timeout: float = 20.0) -> bool:
        """Until ripe detections of ``scene`` arrive and the planner has planned on them or newer ones."""
        target = scene.positions[np.flatnonzero(scene.ripe)[0]]

        def shows_scene() -> bool:
            ripe = self.ripe
            return ripe is not None and any(np.linalg.norm(np.array([p.position.x, p.position.y, p.position.z])
                                                           - target) < 2e-3 for p in ripe.poses)
        if not self.h.spin_until(shows_scene, timeout):
            return False
        since = to_seconds(self.ripe.header.stamp)

        def planned_on_it() -> bool:
            for report in reversed(self.plan_reports[-20:]):
                stamp = stamp_ns(report.detections_stamp)
                if stamp and stamp * 1e-9 >= since - 1e-9:
                    return True
            return False
        return self.h.spin_until(planned_on_it, timeout)

    def resources(self) -> dict[str, tuple[int, int]]:
        """(RSS bytes, open fds) of each node that is alive."""
        return {p.name: (rss_bytes(p.pid), fd_count(p.pid)) for p in (self.sim, self.planner) if p.alive()}


# == soak ===============================================================================================
@dataclass
class SoakResult:
    asked: int
    picks: int                                  # goals sent (pick_next accepted)
    reports: int                                # pick reports received
    outcomes: dict[str, int]
    refused: list[str]                          # pick_next refusals, with the reason
    missing: list[str]                          # picks without a report, or scenes never seen
    samples: dict[str, list[tuple[int, int]]]   # per node: (RSS, fds) after every pick
    alive: bool
    wall_s: float

    def growth(self, name: str) -> tuple[int, int]:
        """(RSS bytes, fds) gained from the end of the warm-up to the last pick."""
        rows = self.samples[name]
        base = rows[min(SOAK_WARMUP, len(rows)) - 1]
        return max(r for r, _ in rows[SOAK_WARMUP - 1:]) - base[0], max(f for _, f in rows[SOAK_WARMUP - 1:]) - base[1]

    def violations(self) -> list[str]:
        out = [] if self.alive else ['a node died']
        out += self.refused + self.missing
        if self.picks != self.asked or self.reports != self.picks:
            out.append(f'{self.picks} picks of {self.asked} sent, {self.reports} reported')
        for name, rows in self.samples.items():
            if not rows:
                out.append(f'{name}: no samples')
                continue
            rss, fds = self.growth(name)
            if rss >= SOAK_RSS_GROWTH:
                out.append(f'{name} RSS +{rss / 2 ** 20:.1f} MB ({self.slope(name) / 1024:.0f} kB/pick)')
            if fds > SOAK_FD_GROWTH:
                out.append(f'{name} +{fds} file descriptors')
        return out

    def slope(self, name: str) -> float:
        """Least-squares RSS growth per pick after the warm-up (bytes per pick)."""
        rss = [r for r, _ in self.samples[name][SOAK_WARMUP - 1:]]
        return float(np.polyfit(np.arange(len(rss)), rss, 1)[0]) if len(rss) > 2 else math.nan

    def summary(self) -> str:
        parts = [f'{self.picks} picks of {self.asked} clusters in {self.wall_s:.0f} s, {self.reports} reported '
                 f'({", ".join(f"{k} {v}" for k, v in sorted(self.outcomes.items()))}); '
                 f'{"both nodes alive" if self.alive else "A NODE DIED"}']
        for name, rows in self.samples.items():
            if not rows:
                continue
            rss, fds = self.growth(name)
            parts.append(f'{name} RSS {rows[0][0] / 2 ** 20:.1f} -> {rows[-1][0] / 2 ** 20:.1f} MB (+{rss / 2 ** 20:.1f} '
                         f'MB after {SOAK_WARMUP} warm-up picks, {self.slope(name) / 1024:.0f} kB/pick), fds '
                         f'{rows[0][1]} -> {rows[-1][1]} (+{fds})')
        if self.refused or self.missing:
            parts.append(f'refused {self.refused[:3]}, missing {self.missing[:3]}')
        return '; '.join(parts)


def write_scene(scene, path: Path) -> Path:
    import yaml
    path.write_text(yaml.safe_dump(scene.to_dict(), sort_keys=False))
    return path


def soak(h: Harness, picks: int = 10, first_seed: int = 0) -> SoakResult:
    """``picks`` consecutive picks, each on a fresh seeded random cluster, through the ROS system."""
    began = time.monotonic()
    clusters = plannable_clusters(picks, first_seed)
    folder = h.workdir / 'scenes'
    folder.mkdir(exist_ok=True)
    paths = [write_scene(scene, folder / f'random_{seed}.yaml') for seed, scene in clusters]
    system = System(h, scene=str(paths[0]), real_time_factor=0.0)
    system.wait_ready()
    outcomes: dict[str, int] = {}
    refused, missing = [], []
    samples: dict[str, list[tuple[int, int]]] = {'harvester_sim_node': [], 'planner_node': []}
    sent = 0
    for k, ((seed, scene), path) in enumerate(zip(clusters, paths)):
        if k > 0:
            result = h.set_parameter('harvester_sim_node', 'scene', str(path))
            if result is None or not result.successful:
                missing.append(f'seed {seed}: scene refused ({None if result is None else result.reason})')
                continue
        if not system.wait_for_scene(scene):
            missing.append(f'seed {seed}: the planner never saw the scene')
            continue
        answer = system.pick_next()
        deadline = time.monotonic() + 5.0         # the planner may not have the last goal's result yet
        while answer is not None and 'in progress' in answer[1] and time.monotonic() < deadline:
            h.spin_for(0.1)
            answer = system.pick_next()
        if answer is None or not answer[0]:
            refused.append(f'seed {seed}: {answer}')
            continue
        sent += 1
        report = system.wait_pick_report(sent, 60.0)
        if report is None:
            missing.append(f'seed {seed}: no pick report')
            break
        outcomes[report.outcome] = outcomes.get(report.outcome, 0) + 1
        if not (system.sim.alive() and system.planner.alive()):
            break
        for name, row in system.resources().items():
            samples[name].append(row)
    h.spin_for(0.5)
    return SoakResult(asked=picks, picks=sent, reports=len(system.pick_reports), outcomes=outcomes,
                      refused=refused, missing=missing, samples=samples,
                      alive=system.sim.alive() and system.planner.alive(), wall_s=time.monotonic() - began)


# == faults ==============================================================================================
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


def sim_killed(h: Harness) -> FaultResult:
    """(a) SIGKILL the simulation during a goal: the planner notices within NOTICE_WITHIN s, says why, and
    picks again through a new simulation."""
    with timed(FaultResult('simulation SIGKILLed during a goal')) as result:
        system = System(h, scene='c_iv', real_time_factor=1.0)
        system.wait_ready()
        if not result.check('pick_next accepted', (system.pick_next() or (False,))[0]):
            return result
        h.spin_for(0.5)
        mark = len(system.planner.text())
        system.sim.kill()
        killed = time.monotonic()
        noticed = h.spin_until(lambda: PICK_FAILED.search(system.planner.text()[mark:]) is not None,
                               NOTICE_WITHIN + 1.0)
        delay = time.monotonic() - killed
        line = PICK_FAILED.search(system.planner.text()[mark:])
        result.figures['noticed after'] = f'{delay:.2f} s' if noticed else f'not within {delay:.0f} s'
        result.figures['planner said'] = repr(line.group(0)[:120]) if line else None
        result.check(f'the planner reports the pick failed within {NOTICE_WITHIN:g} s', noticed
                     and delay <= NOTICE_WITHIN)
        result.check('the planner is alive', system.planner.alive())
        planned = len(system.plan_reports)
        system.start_sim()
        result.check('plans resume with the new simulation', system.wait_planning(15.0, after=planned))
        # The first goal may still go to the dead server (its endpoints stay known to DDS until their lease,
        # 20 s, runs out): the planner then fails that pick after its feedback timeout; a later one works.
        reports, attempts, picked = len(system.pick_reports), 0, False
        while attempts < 3 and not picked:
            attempts += 1
            mark = len(system.planner.text())
            answer = system.pick_next()
            if answer is None or not answer[0]:
                h.spin_for(1.0)
                continue
            picked = h.spin_until(lambda: len(system.pick_reports) > reports
                                  or PICK_FAILED.search(system.planner.text()[mark:]) is not None, 30.0) \
                and len(system.pick_reports) > reports
        result.figures['pick_next tries after the restart'] = attempts
        result.check('a later pick_next works: the new simulation reports the pick', picked)
    return result


#: A simulation this much slower than real time publishes feedback less than once per feedback_timeout.
SLOW_FACTOR = 0.02


def slow_simulation(h: Harness, seconds: float = 8.0) -> FaultResult:
    """(e) Not a fault: a simulation at SLOW_FACTOR x real time, whose feedback (20 per simulated second)
    arrives every 2.5 wall s, against a feedback timeout of 1 s. The planner must not take it for a dead
    controller; the pick ends reported once the simulation speeds up again."""
    with timed(FaultResult(f'simulation at {SLOW_FACTOR:g} x real time during a goal')) as result:
        system = System(h, scene='c_iv', real_time_factor=1.0)
        system.wait_ready()
        answer = h.set_parameter('harvester_sim_node', 'real_time_factor', SLOW_FACTOR)
        if not result.check('real_time_factor lowered', answer is not None and answer.successful):
            return result
        h.spin_for(1.0)
        mark, reports = len(system.planner.text()), len(system.pick_reports)
        if not result.check('pick_next accepted', (system.pick_next() or (False,))[0]):
            return result
        h.spin_for(seconds)
        line = PICK_FAILED.search(system.planner.text()[mark:])
        result.figures['planner said'] = repr(line.group(0)[:120]) if line else None
        result.check(f'no pick failed in {seconds:g} wall s of a slow but live simulation', line is None)
        h.set_parameter('harvester_sim_node', 'real_time_factor', 0.0)
        result.check('the pick is reported once the simulation is fast again',
                     system.wait_pick_report(reports + 1, 30.0) is not None)
    return result


#: Fault (b)'s check that planner_node gets wrong when its first detections arrive before the first joint state.
FIRST_PLAN_AT_THE_ARM = 'its first plan starts at FK of the current joints'


def planner_killed(h: Harness) -> FaultResult:
    """(b) SIGKILL the planner during a goal: the controller finishes the goal and holds without drifting; a
    restarted planner plans from where the arm is."""
    from iprompt_ros.kinematics import ScaraKinematics
    from iprompt_ros.params import PlannerParams

    with timed(FaultResult('planner SIGKILLed during a goal')) as result:
        system = System(h, scene='c_iii', real_time_factor=1.0)
        system.wait_ready()
        if not result.check('pick_next accepted', (system.pick_next() or (False,))[0]):
            return result
        h.spin_for(0.6)
        system.planner.kill()
        report = system.wait_pick_report(1, 20.0)
        if not result.check('the controller ends the goal and reports the pick', report is not None):
            return result
        result.figures['outcome'] = report.outcome
        result.check('the goal was not aborted for the lost client', report.outcome != 'aborted')
        h.spin_for(0.3)                      # the cut's last motion
        held = system.position()
        start = len(system.joints)
        h.spin_for(HOLD_SECONDS)
        rows = system.joints[start:]
        drift = np.max(np.abs(np.array([q for _, q, _, _ in rows]) - held), axis=0) if rows else np.full(3, np.inf)
        speed = np.max(np.abs(np.array([v for _, _, v, _ in rows])), axis=0) if rows else np.full(3, np.inf)
        result.figures['drift over hold'] = np.round(drift, 7).tolist()
        result.check(f'{len(rows)} joint states over {HOLD_SECONDS:g} s stay within {DRIFT_TOLERANCE} of the held '
                     f'position', len(rows) > 10 and np.all(drift <= DRIFT_TOLERANCE))
        result.check('the arm is at rest', np.all(speed <= 1e-3))
        planned = len(system.plan_reports)
        system.start_planner()
        if not result.check('the restarted planner plans', system.wait_planning(30.0, after=planned)):
            return result
        first = system.plan_reports[planned].start
        now = system.position()
        expected = ScaraKinematics(PlannerParams.default().arm).forward(now)[0]
        start_point = np.array([first.x, first.y, first.z])
        gap = float(np.linalg.norm(start_point - expected))
        result.figures['first plan start - FK(joints)'] = f'{gap * 1e3:.3f} mm'
        result.check(FIRST_PLAN_AT_THE_ARM, gap <= 1e-4)
    return result


#: Fault (b): joint positions while holding may move this much (m, rad). Holding is a constant reference
#: under computed torque with gravity compensation: the only disturbance is the stems' springs against the
#: funnel, which move the arm by micrometres (measured: below 1e-5); 1 mm / 1 mrad is well clear of that
#: and far below any real drift (a dropped hold sags the z joint by centimetres within a second).
DRIFT_TOLERANCE = 1e-3
HOLD_SECONDS = 3.0


def reset_mid_run(h: Harness, delays: tuple[float, ...] = (0.3, 1.1, 1.5)) -> FaultResult:
    """(c) ~/reset while goals run (approach, the passage or push, the final rise): no crash, the goal ends
    reported, plans and picks resume; /clock never goes back. The delays fall within C_IV's pick, which
    the time-optimal timing brought to about 1.5 s of motion (2.2 s with the uniform timing)."""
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
            if not result.check(f'pick_next accepted (reset after {delay:g} s)', (system.pick_next() or (False,))[0]):
                break
            h.spin_for(delay)
            mark = len(system.planner.text())
            answer = system.reset()
            result.check(f'~/reset answers after {delay:g} s', answer is not None and answer[0])
            report = system.wait_pick_report(reports + 1, 10.0)
            outcomes.append(report.outcome if report else None)
            result.check(f'the pick under way is reported (reset after {delay:g} s)', report is not None)
            result.check('the planner learns the pick ended', h.spin_until(
                lambda: 'pick of ' in system.planner.text()[mark:], 5.0))
            result.check('plans resume after the reset', system.wait_planning(10.0))
            result.check('both nodes alive', system.sim.alive() and system.planner.alive())
        reports = len(system.pick_reports)
        answer = system.pick_next()
        if result.check('a pick after the resets is accepted', answer is not None and answer[0]):
            report = system.wait_pick_report(reports + 1, 30.0)
            result.check('... and reported', report is not None)
            outcomes.append(report.outcome if report else None)
        result.figures['outcomes'] = outcomes
        result.check('/clock never goes back', len(clock) > 10 and all(b >= a for a, b in zip(clock, clock[1:])))
    return result


def two_demos(workdir: Path, domain: int | None = None, context=None) -> FaultResult:
    """(d) ``iprompt-demo --scenes c_iv --no-record`` twice at once on two domains: both succeed and a probe
    on the first domain sees one of each node only."""
    with timed(FaultResult('two demos on two ROS domains')) as result:
        first = free_domain() if domain is None else domain
        domains = (first, free_domain(exclude=(first,)))
        demos = []
        for d in domains:
            cwd = Path(workdir) / f'demo_domain_{d}'
            cwd.mkdir(parents=True, exist_ok=True)
            log = cwd / 'demo.log'
            # at real time (a pick then lasts 2.4 s) so that the probe has time to look at the graph
            demos.append(Process(f'demo on domain {d}', subprocess.Popen(
                [sys.executable, '-m', 'iprompt_ros.tools.demo', '--scenes', 'c_iv', '--no-record',
                 '--real-time-factor', '1'], env=node_env(d), cwd=cwd, stdout=log.open('w'),
                stderr=subprocess.STDOUT, start_new_session=True), log))
        seen: dict[str, int] = {}
        probe = Harness(Path(workdir) / 'probe', domain=first, context=context)
        try:
            wanted = ('harvester_sim_node', 'planner_node', 'harvester_demo')
            deadline = time.monotonic() + 120.0
            while any(demo.alive() for demo in demos) and time.monotonic() < deadline:
                probe.spin_for(0.1)
                names = [name for name, _ in probe.node.get_node_names_and_namespaces()]
                for name in set(names):
                    seen[name] = max(seen.get(name, 0), names.count(name))
                clock_publishers = probe.node.count_publishers('/clock')
                seen['/clock publishers'] = max(seen.get('/clock publishers', 0), clock_publishers)
        finally:
            probe.close()
            for demo in demos:
                demo.stop(timeout=20.0)
        result.figures['domains'] = list(domains)
        result.figures['probe saw (most at once)'] = {k: v for k, v in sorted(seen.items())}
        for demo in demos:
            result.check(f'{demo.name} succeeds', demo.popen.returncode == 0
                         and '1 of 1 picks succeeded' in demo.text())
        result.check('the probe saw the first demo\'s nodes', all(seen.get(n, 0) >= 1 for n in wanted))
        result.check('... and never the other demo\'s', all(seen.get(n, 0) <= 1 for n in wanted)
                     and seen.get('/clock publishers', 0) == 1)
    return result


# == parameters ==========================================================================================
#: Out-of-range changes at run time: (node, parameter, value). Each must be refused with a reason.
BAD_PARAMETERS = [
    ('planner_node', 'promp.switch_time', 1.5),                 # outside (0, promp.duration)
    ('planner_node', 'sip.cluster_radius', -1.0),               # below its declared range
    ('planner_node', 'max_fruits', 0),                          # integer range [1, 1e7]
    ('planner_node', 'table_top_z', 100.0),                     # [-10, 10]
    ('planner_node', 'arm.velocity_max', [-1.0, 2.0, 2.0]),     # a negative speed limit
    ('planner_node', 'promp.n_steps', 'many'),                  # wrong type
    ('planner_node', 'goal_time_tolerance', math.nan),          # NaN
    ('harvester_sim_node', 'real_time_factor', -1.0),           # [0, 1000]
    ('harvester_sim_node', 'detection_noise', 1.0),             # [0, 0.1]
    ('harvester_sim_node', 'default_path_tolerance', [0.1, 0.1]),             # one per joint
    ('harvester_sim_node', 'default_goal_tolerance', [math.nan, 0.0, 0.0]),   # finite
    ('harvester_sim_node', 'scene', 'no_such_scene'),           # neither a file nor a bundled scene
    ('harvester_sim_node', 'controller.kp', [1.0, 1.0, 1.0]),   # read-only
    ('harvester_sim_node', 'clock_period', 0.0),                # [1e-4, 1]
    ('harvester_sim_node', 'state_rate', 'fast'),               # wrong type
]


@dataclass
class ParameterCase:
    node: str
    name: str
    value: object
    refused: bool
    reason: str
    before: object
    after: object

    @property
    def ok(self) -> bool:
        same = self.before == self.after or (isinstance(self.before, float) and math.isnan(self.before)
                                            and math.isnan(self.after))
        return self.refused and bool(self.reason.strip()) and same and self.before is not None


def parameter_refusals(h: Harness, system: System | None = None) -> list[ParameterCase]:
    """Every :data:`BAD_PARAMETERS` change through SetParameters; the value before and after each."""
    system = system or System(h, scene='c_iv', real_time_factor=0.0)
    system.wait_ready()
    cases = []
    for node, name, value in BAD_PARAMETERS:
        before = h.get_parameter(node, name)
        answer = h.set_parameter(node, name, value)
        after = h.get_parameter(node, name)
        cases.append(ParameterCase(node, name, value, answer is not None and not answer.successful,
                                   '' if answer is None else answer.reason, before, after))
    return cases


# == action fuzz =========================================================================================
def arm_limits() -> dict[str, np.ndarray]:
    """The limits the fuzz checks joint_states against, from config/planner.yaml and config/harvester_sim.yaml.

    ``position_slack`` (m, rad, rad) is the overshoot allowed beyond the position limits: the controller
    clips its reference to the limits, and the arm tracks it through computed torque whose error obeys
    e'' + kd e' + kp e = 0 (critically damped, omega = sqrt(kp) = 30 rad/s). A reference that stops dead
    (a hold, a preemption, the clip at a limit) while the arm moves at v leaves e(t) = v t exp(-omega t),
    whose peak is v / (e omega): at the speed limit 6.1 mm for z and 24.5 mrad for the revolute joints.
    With the efforts saturated the arm brakes later (23.4 mrad measured at a limit), so the slack is that of
    the simulation's hard stops, twice this (iprompt_ros.sim.world): the arm never reaches them.
    ``velocity_factor`` is the speed allowed above ``arm.velocity_max``: the same error makes the joint
    velocity swing back by v exp(-2) (13.5 %) at t = 2 / omega, which adds to a reference that has reversed
    to full speed by then; 1 + exp(-2). Efforts are clipped by the controller: no slack.
    """
    from iprompt_ros.params import PlannerParams
    from iprompt_ros.sim.params import SimParams

    arm, controller = PlannerParams.default().arm, SimParams.default().controller
    velocity_max = np.array(arm.velocity_max)
    return {'names': tuple(arm.joint_names), 'position_min': np.array(arm.position_min), 'position_max': np.array(arm.position_max),
            'velocity_max': velocity_max, 'effort_max': np.array(controller.effort_max),
            'position_slack': 2.0 * controller.tracking_overshoot(velocity_max), 'velocity_factor': np.full(3, 1.0 + math.exp(-2.0))}


@dataclass
class FuzzCase:
    """One hostile input, as a recipe: :meth:`build` turns it into a message against the arm's state then.

    Positions are drawn in the arm's joint order, absolute or (``relative``) as offsets from where the arm
    is when the input is sent, so that a good share of the valid trajectories start near the arm and move
    it fast; ``corrupt`` then breaks one thing in the message.
    """

    via: str                          # 'action' or 'topic'
    names: list[str]                  # joint_names as sent
    rows: np.ndarray                  # (n, 3) positions or offsets, arm order
    relative: bool
    speed: float                      # times from the distances at this fraction of the speed limits
    first_time: float                 # time_from_start of the first point when not relative
    corrupt: str
    corrupt_at: int
    corrupt_value: float
    velocities: str
    accelerations: str
    stamp_offset: float | None        # header stamp = sim time + this (None: stamp 0)
    path_tolerance: list = field(default_factory=list)
    goal_tolerance: list = field(default_factory=list)
    goal_time: float = 0.0
    extra: str = ''
    wait: float = 0.1                 # wall seconds to watch before the next input
    cancel: bool = False              # cancel this goal half-way through ``wait``
    reset: bool = False               # ~/reset after it (puts the fruits back)

    def build(self, q_now: np.ndarray, t_now: float):
        """The FollowJointTrajectory goal or JointTrajectory message of this case."""
        from builtin_interfaces.msg import Duration, Time
        from control_msgs.action import FollowJointTrajectory
        from control_msgs.msg import JointComponentTolerance
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectory

        from iprompt_ros.ros.stamps import sec_nanosec

        def int32(sec: int) -> int:            # a far-off time still fits the message's int32
            return max(min(sec, 2 ** 31 - 1), -2 ** 31)

        limits = arm_limits()
        low, high, vmax = limits['position_min'], limits['position_max'], limits['velocity_max']
        arm_names = list(limits['names'])
        rows = np.array(self.rows, dtype=float).reshape(-1, 3)
        if self.relative:
            rows = np.clip(q_now + rows, low, high)
        if self.corrupt == 'value' and len(rows):
            rows[self.corrupt_at % len(rows), self.corrupt_at % 3] = self.corrupt_value
        if self.corrupt == 'outside' and len(rows):
            k = self.corrupt_at % len(rows)
            rows[k, self.corrupt_at % 3] = (high if self.corrupt_value > 0 else low)[self.corrupt_at % 3] \
                + self.corrupt_value
        times, previous = [], q_now if self.relative else None
        t = 0.0 if self.relative else self.first_time
        for row in rows:
            if previous is not None:
                with np.errstate(all='ignore'):    # hostile values: the time of that point is then 1 s
                    gap = np.nan_to_num(np.abs(row - previous) / vmax, nan=1.0, posinf=1.0, neginf=1.0).max()
                t += max(float(gap) / self.speed, MIN_SEGMENT)
            times.append(t)
            previous = row
        if self.corrupt == 'times' and len(times) > 1:
            k = 1 + self.corrupt_at % (len(times) - 1)
            if self.corrupt_value > 0.5:
                times[k - 1], times[k] = times[k], times[k - 1]
            elif self.corrupt_value > 0:
                times[k] = times[k - 1]
            elif self.corrupt_value > -0.5:
                times[0] = -1.0
            else:
                times[-1] = 1e6
        message = JointTrajectory(joint_names=list(self.names))
        order = [arm_names.index(n) if n in arm_names else k % 3 for k, n in enumerate(self.names)]
        for i, (row, t) in enumerate(zip(rows, times)):
            values = [float(row[j]) for j in order]
            if self.corrupt == 'length' and i == self.corrupt_at % len(rows):
                values = values[:self.corrupt_at % 3] if self.corrupt_value < 0 else values + [0.0]
            width = len(values)
            t = min(t, 2e9) if math.isfinite(t) else 2e9        # a far-off point: its time is still an int32
            sec, nanosec = sec_nanosec(t)
            point = JointTrajectoryPoint(positions=values, time_from_start=Duration(sec=int32(sec), nanosec=nanosec))
            mode = self.velocities
            if mode == 'zero' or (mode == 'some' and i % 2 == 0):
                point.velocities = [0.0] * width
            elif mode == 'finite':
                point.velocities = [float(self.speed * vmax[j] * math.sin(7.0 * i + j)) for j in order][:width]
            elif mode == 'huge':
                point.velocities = [self.corrupt_value * 1e3 or 1e308] * width
            elif mode == 'nan':
                point.velocities = [math.nan] * width
            elif mode == 'short':
                point.velocities = [0.0]
            elif mode == 'fast_end' and i == len(rows) - 1:
                point.velocities = [float(2.5 * vmax[j]) for j in order][:width]
            if self.accelerations == 'huge':
                point.accelerations = [1e9] * width
            elif self.accelerations == 'nan':
                point.accelerations = [math.nan] * width
            elif self.accelerations == 'some' and i == 0:
                point.accelerations = [0.0] * width
            elif self.accelerations == 'effort':
                point.effort = [1e6] * width
            message.points.append(point)
        if self.stamp_offset is not None:
            sec, nanosec = sec_nanosec(min(max(t_now + self.stamp_offset, 1e-9), 2 ** 31 - 1))
            message.header.stamp = Time(sec=sec, nanosec=nanosec)
        if self.via == 'topic':
            return message
        goal = FollowJointTrajectory.Goal(trajectory=message, path_tolerance=list(self.path_tolerance),
                                          goal_tolerance=list(self.goal_tolerance))
        sec, nanosec = sec_nanosec(self.goal_time)
        goal.goal_time_tolerance = Duration(sec=int32(sec), nanosec=nanosec)
        if self.extra == 'multi_dof':
            goal.multi_dof_trajectory = MultiDOFJointTrajectory(joint_names=['virtual_joint'])
        elif self.extra == 'component':
            goal.component_path_tolerance = [JointComponentTolerance(joint_name=arm_names[0], component=1,
                                                                     position=0.1)]
        return goal


#: Shortest time between generated points (s).
MIN_SEGMENT = 1e-3


class ArmUnderTest:
    """A harvester_sim_node of its own on ``h``, publishing joint_states after every physics step (their
    ``rows``), and a FollowJointTrajectory client to send it goals one at a time."""

    def __init__(self, h: Harness, **sim_parameters) -> None:
        from control_msgs.action import FollowJointTrajectory
        from rclpy.action import ActionClient
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        self.h, self.limits = h, arm_limits()
        h.start('harvester_sim_node', node_argv(SIM, state_rate=1000.0, clock_period=0.004, **sim_parameters))
        self.rows: list = []
        h.node.create_subscription(JointState, '/joint_states', self.rows.append,
                                   QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE))
        self.action = ActionClient(h.node, FollowJointTrajectory, ACTION)
        if not (self.action.wait_for_server(timeout_sec=30.0) and h.spin_until(lambda: len(self.rows) > 10, 30.0)):
            raise RuntimeError('harvester_sim_node did not come up')

    def run(self, points, timeout: float = 30.0) -> tuple[str | None, str]:
        """Send a goal of ``points`` (trajectory_msgs/JointTrajectoryPoint, arm order) and wait for its result:
        (error code name, error_string); (None, 'no result') if none comes."""
        from control_msgs.action import FollowJointTrajectory
        from trajectory_msgs.msg import JointTrajectory

        from iprompt_ros.ros.trajectory_goals import ERROR_NAMES

        goal = FollowJointTrajectory.Goal(trajectory=JointTrajectory(joint_names=list(self.limits['names']),
                                                                     points=points))
        future = self.action.send_goal_async(goal)
        if self.h.spin_until(future.done, 10.0) and future.result().accepted:
            result = future.result().get_result_async()
            if self.h.spin_until(result.done, timeout):
                answer = result.result().result
                return ERROR_NAMES.get(answer.error_code), answer.error_string
        return None, 'no result'

    def peaks_since(self, before: int) -> tuple[list, np.ndarray, np.ndarray]:
        """The joint states after the first ``before``, and their peak |velocity| and |effort| (3,) each."""
        taken = self.rows[before:]
        if not taken:
            return taken, np.full(3, np.nan), np.full(3, np.nan)
        return (taken, np.max(np.abs([r.velocity for r in taken]), axis=0),
                np.max(np.abs([r.effort for r in taken]), axis=0))

    def close(self) -> None:
        self.action.destroy()


def sub_step_kick(h: Harness) -> dict[str, object]:
    """A valid goal shorter than one physics step (1 mrad of shoulder in 2 ms, twice): the peak joint speeds
    it causes, against ``arm.velocity_max``."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectoryPoint

    # In real time: as fast as it can run, the simulation would publish joint_states faster than this
    # process reads them, and the last one read would not be where the arm is.
    arm = ArmUnderTest(h, scene='', real_time_factor=1.0)
    rows, limits = arm.rows, arm.limits
    # Where the fuzz met it: elbow folded (less inertia about the shoulder), reached slowly, then at rest.
    approach = arm.run([JointTrajectoryPoint(positions=[0.2057, 1.3793, 2.5861], time_from_start=Duration(sec=4))],
                       timeout=20.0)
    if approach[0] != 'SUCCESSFUL' or not h.spin_until(
            lambda: np.max(np.abs(rows[-1].velocity)) < 1e-3, 5.0):
        raise RuntimeError(f'the arm did not come to rest at the start: {approach}')
    q = np.array(rows[-1].position)
    target = np.clip(q + [0.0, -1e-3, -4e-4], limits['position_min'], limits['position_max']).tolist()
    before = len(rows)
    outcome, text = arm.run([JointTrajectoryPoint(positions=target, time_from_start=Duration(nanosec=2_000_000)),
                             JointTrajectoryPoint(positions=target, time_from_start=Duration(nanosec=4_000_000))],
                            timeout=20.0)
    h.spin_for(0.5)
    arm.close()
    _, speeds, _ = arm.peaks_since(before)
    return {'result': outcome, 'error_string': text, 'peak_speed': speeds.tolist(),
            'ratio': (speeds / limits['velocity_max']).round(3).tolist()}


def table_slam(h: Harness) -> dict[str, object]:
    """A goal within the joint limits and speed limits that would lift the funnel into the underside of a table
    top (z 0.51, the table at 0.40) and sweep it along and off the edge (the fuzz's find: joints at several
    times their speed limits). The controller must refuse it (``controller.table_clearance``): its result,
    the highest z joint position and the peak joint speeds against ``arm.velocity_max``. The scene has the
    tables and one fruit out of reach (nothing to pick)."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectoryPoint

    scene = h.workdir / 'far_fruit.yaml'
    scene.write_text('description: the tables, and one fruit out of the arm\'s reach\nframe_id: arm_base\n'
                     'table_top_z: 0.4\nfruits:\n- {id: far, ripe: true, position: [1.5, 0.3, 0.3], '
                     'stem_root: [1.5, 0.3, 0.4]}\n')
    arm = ArmUnderTest(h, scene=str(scene), real_time_factor=0.0)
    before = len(arm.rows)
    outcome, text = arm.run([
        JointTrajectoryPoint(positions=[0.51, 2.529, 3.027], time_from_start=Duration(sec=2, nanosec=500_000_000)),
        JointTrajectoryPoint(positions=[0.51, 0.473, 1.515], time_from_start=Duration(sec=4, nanosec=145_000_000))])
    h.spin_for(0.3)
    arm.close()
    taken, speeds, efforts = arm.peaks_since(before)
    limits = arm.limits
    return {'result': outcome, 'error_string': text, 'peak_speed': speeds.tolist(),
            'ratio': (speeds / limits['velocity_max']).round(3).tolist(),
            'effort_ratio': (efforts / limits['effort_max']).round(3).tolist(),
            'highest_z': float(max(r.position[0] for r in taken)) if taken else math.nan}


def fuzz_strategy():
    """Hypothesis strategy of :class:`FuzzCase`: plausible trajectories (a good share valid, near the speed
    and position limits) mixed with wrong, missing and duplicated joints, NaN / inf / huge values, empty and
    oversized point lists, decreasing times, huge velocities and accelerations, bad tolerances and stamps in
    the past and future."""
    from control_msgs.msg import JointTolerance
    from hypothesis import strategies as st

    limits = arm_limits()
    names = list(limits['names'])
    low, high = limits['position_min'], limits['position_max']
    span = high - low
    hostile = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e6, -1e6, 5e-324])
    joint_names = st.sampled_from(['good'] * 12 + ['missing', 'twice', 'unknown', 'empty', 'extra', 'blank']).flatmap(
        lambda how: st.permutations(names).map(lambda n: {
            'good': n, 'missing': n[:2], 'twice': n + [n[0]], 'unknown': [n[0], n[1], 'wrist'], 'empty': [],
            'extra': n + ['scara_extra_joint'], 'blank': ['', '', '']}[how]))
    tolerance_value = st.sampled_from([0.0, 0.0, -1.0, 1e-6, 0.01, 0.1, 1.0, math.inf, -math.inf, math.nan])
    tolerance = st.builds(JointTolerance, name=st.sampled_from(names * 3 + ['wrist', '']), position=tolerance_value,
                          velocity=tolerance_value, acceleration=tolerance_value)
    tolerances = st.one_of(st.just([]), st.just([]), st.just([]), st.lists(tolerance, max_size=4))

    @st.composite
    def case(draw) -> FuzzCase:
        n = draw(st.sampled_from([1, 1, 2, 2, 3, 3, 4, 5, 6, 8, 0, 60, 300, 2500]))
        relative = draw(st.sampled_from([True, True, True, False]))
        scale = draw(st.sampled_from([0.02, 0.1, 0.3, 1.0]))
        head = min(n, 4)
        if relative:
            rows = [np.array(draw(st.tuples(*[st.floats(-1.0, 1.0)] * 3))) * span * scale for _ in range(head)]
        else:
            rows = [np.array(draw(st.tuples(*[st.one_of(st.floats(float(a), float(b)), st.sampled_from(
                [float(a), float(b)])) for a, b in zip(low, high)]))) for _ in range(head)]
        rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
        while len(rows) < n:                       # the rest of a long trajectory: a random walk
            step = rng.uniform(-0.01, 0.01, 3) * span
            rows.append(rows[-1] + step if relative else np.clip(rows[-1] + step, low, high))
        via = draw(st.sampled_from(['action', 'action', 'topic']))
        return FuzzCase(
            via=via, names=draw(joint_names), rows=np.array(rows).reshape(-1, 3), relative=relative,
            speed=draw(st.sampled_from([0.1, 0.3, 0.5, 0.6, 0.66, 0.7, 0.9, 1.0, 1.3])),
            first_time=draw(st.sampled_from([0.0, 0.5, 1.0, 2.0, 3.0])),
            corrupt=draw(st.sampled_from(['none'] * 8 + ['value', 'outside', 'times', 'length'])),
            corrupt_at=draw(st.integers(0, 2 ** 16)),
            corrupt_value=draw(st.one_of(hostile, st.sampled_from([1e-3, -1e-3, 0.5, -0.5, 1e-12]),
                                         st.floats(-1.0, 1.0))),
            velocities=draw(st.sampled_from(['none'] * 6 + ['zero', 'finite', 'finite', 'huge', 'nan', 'some',
                                                           'short', 'fast_end'])),
            accelerations=draw(st.sampled_from(['none'] * 6 + ['huge', 'nan', 'some', 'effort'])),
            stamp_offset=draw(st.sampled_from([None] * 6 + [-3.0, -0.5, -0.01, 0.2, 1.0, 3.0, -1e6, 100.0, 1e9])),
            path_tolerance=draw(tolerances), goal_tolerance=draw(tolerances),
            goal_time=draw(st.sampled_from([0.0, 0.0, 0.5, 5.0, -1.0, 1e6])),
            extra=draw(st.sampled_from([''] * 20 + ['multi_dof', 'component'])),
            wait=draw(st.sampled_from([0.0, 0.02, 0.05, 0.1, 0.1, 0.2, 0.3])),
            cancel=draw(st.sampled_from([False] * 9 + [True])),
            reset=draw(st.sampled_from([False] * 40 + [True])))

    return case()


def describe(message) -> str:
    trajectory = getattr(message, 'trajectory', message)
    points = trajectory.points
    with np.errstate(all='ignore'):
        head = [np.round(list(pt.positions), 4).tolist() for pt in points[:2]]
    times = [round(pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9, 4) for pt in points[:3]]
    return (f'{type(message).__name__}: joints {list(trajectory.joint_names)}, {len(points)} points {head}... at '
            f'{times}..., stamp {to_seconds(trajectory.header.stamp):.3f}')


@dataclass
class FuzzResult:
    goals: int = 0
    topic_messages: int = 0
    cancels: int = 0
    resets: int = 0
    refused: int = 0                          # refusals logged by the node (goal ... refused / message refused)
    executed: int = 0                         # trajectories the node started
    results: dict[str, int] = field(default_factory=dict)   # results received, by error code name
    joint_states: int = 0
    worst: dict[str, list[float]] = field(default_factory=dict)   # per check: worst value per joint
    escapes: list[str] = field(default_factory=list)           # joint states beyond the bounds; node errors
    alive: bool = True
    final_goal: str = ''
    wall_s: float = 0.0

    @property
    def inputs(self) -> int:
        return self.goals + self.topic_messages

    def summary(self) -> str:
        worst = '; '.join(f'{k} {np.round(v, 4).tolist()}' for k, v in self.worst.items())
        return (f'{self.inputs} inputs in {self.wall_s:.0f} s ({self.goals} goals, {self.topic_messages} topic '
                f'messages, {self.cancels} cancels, {self.resets} resets): {self.refused} refused with a reason, '
                f'{self.executed} executed; results {dict(sorted(self.results.items()))}; {self.joint_states} '
                f'joint states checked, worst: {worst}; escapes {len(self.escapes)}'
                + (f' {self.escapes[:3]}' if self.escapes else '')
                + f'; node {"alive" if self.alive else "DIED"}; final goal {self.final_goal}')


def action_fuzz(h: Harness, examples: int = 300, seconds: float = 60.0, seed: int | None = None) -> FuzzResult:
    """Hypothesis-generated inputs at a running harvester_sim_node (scene c_iv, as fast as it can run) while
    every joint state is checked against :func:`arm_limits`."""
    from builtin_interfaces.msg import Duration, Time
    from control_msgs.action import FollowJointTrajectory
    from hypothesis import HealthCheck, Phase, given, seed as hypothesis_seed, settings
    from rclpy.action import ActionClient
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from iprompt_ros.params import PlannerParams
    from iprompt_ros.ros.trajectory_goals import ERROR_NAMES

    began = time.monotonic()
    limits = arm_limits()
    result = FuzzResult(worst={'position below min': [0.0] * 3, 'position above max': [0.0] * 3,
                               '|velocity| / velocity_max': [0.0] * 3, '|effort| / effort_max': [0.0] * 3})
    # (worst values start at 0: a position inside its limits counts as 0 beyond them)
    sim = h.start('harvester_sim_node', node_argv(SIM, scene='c_iv', real_time_factor=0.0, state_rate=1000.0))
    states: list[bytes] = []
    clock = [0.0]
    deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
    draining_subscription(h.node, JointState, '/joint_states', deep, lambda data, _: states.append(data))
    h.node.create_subscription(Clock, '/clock', lambda m: clock.__setitem__(0, to_seconds(m.clock)),
                               QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    action = ActionClient(h.node, FollowJointTrajectory, ACTION)
    topic = h.node.create_publisher(JointTrajectory, TOPIC, 10)
    reset = h.node.create_client(Trigger, '/harvester_sim_node/reset')
    if not (action.wait_for_server(timeout_sec=30.0) and h.spin_until(lambda: states and clock[0] > 0, 30.0)):
        raise RuntimeError(f'harvester_sim_node did not come up (see {sim.log})')
    recent: list[str] = []
    handles: list = []
    last_q = [np.zeros(3)]

    def on_result(future) -> None:
        code = future.result().result.error_code
        name = ERROR_NAMES.get(code, str(code))
        result.results[name] = result.results.get(name, 0) + 1

    def on_response(future) -> None:
        handle = future.result()
        if handle is not None and handle.accepted:
            handles.append(handle)
            handle.get_result_async().add_done_callback(on_result)

    keys = tuple(result.worst)

    def check_states() -> None:
        rows = [deserialize(data, JointState) for data in states]
        states.clear()
        if rows:
            last_q[0] = np.array(rows[-1].position)
        for message in rows:
            q, v, e = (np.array(message.position), np.array(message.velocity), np.array(message.effort))
            result.joint_states += 1
            values = dict(zip(keys, (limits['position_min'] - q, q - limits['position_max'],
                                     np.abs(v) / limits['velocity_max'], np.abs(e) / limits['effort_max'])))
            for key in keys:
                result.worst[key] = np.maximum(result.worst[key], values[key]).tolist()
            now = to_seconds(message.header.stamp)
            problems = []
            if np.any(values[keys[0]] > limits['position_slack']) or np.any(values[keys[1]] > limits['position_slack']):
                problems.append(f'position {q.tolist()} outside the limits')
            if np.any(values[keys[2]] > limits['velocity_factor']):
                problems.append(f'velocity {v.tolist()} above the limits')
            if np.any(values[keys[3]] > 1.0 + 1e-9) or not np.all(np.isfinite(e)):
                problems.append(f'effort {e.tolist()} above the limits')
            if problems:
                result.escapes.append(f'{"; ".join(problems)} at {now:.3f} s after {recent[-2:]}')

    deadline = began + seconds

    @settings(max_examples=examples, deadline=None, database=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
    @given(case=fuzz_strategy())
    def one(case: FuzzCase) -> None:
        if time.monotonic() > deadline or not sim.alive():
            return
        message = case.build(np.array(deserialize(states[-1], JointState).position) if states else last_q[0],
                             clock[0])
        recent.append(describe(message))
        del recent[:-5]
        if case.via == 'action':
            result.goals += 1
            action.send_goal_async(message).add_done_callback(on_response)
        else:
            result.topic_messages += 1
            topic.publish(message)
        h.spin_for(case.wait / 2 if case.cancel else case.wait)
        if case.cancel and handles:
            result.cancels += 1
            handles[-1].cancel_goal_async()
            h.spin_for(case.wait / 2)
        if case.reset:
            result.resets += 1
            reset.call_async(Trigger.Request())
        check_states()
        if not sim.alive():
            result.escapes.append(f'harvester_sim_node died after {recent[-2:]}')
            raise AssertionError(result.escapes[-1])

    if seed is not None:
        one = hypothesis_seed(seed)(one)
    one()
    # Still serving: a plain valid goal from where the arm is, after a reset, succeeds.
    h.spin_for(0.5)
    check_states()
    result.alive = sim.alive()
    if result.alive:
        answer = h.call(Trigger, '/harvester_sim_node/reset', Trigger.Request())
        h.spin_for(0.3)
        check_states()
        q = last_q[0]
        if answer is not None:
            target = np.clip(np.array(q) + [0.02, 0.05, -0.05], limits['position_min'], limits['position_max'])
            goal = FollowJointTrajectory.Goal(trajectory=JointTrajectory(
                joint_names=list(PlannerParams.default().arm.joint_names),
                points=[JointTrajectoryPoint(positions=target.tolist(), time_from_start=Duration(sec=2))]))
            future = action.send_goal_async(goal)
            if h.spin_until(future.done, 10.0) and future.result().accepted:
                outcome = future.result().get_result_async()
                if h.spin_until(outcome.done, 30.0):
                    r = outcome.result().result
                    result.final_goal = f'{ERROR_NAMES.get(r.error_code, r.error_code)} ({r.error_string[:60]})'
        check_states()
    text = sim.text()
    # Refusals are logged at most 10 a second; a line logged after some were not says how many.
    result.refused = len(re.findall(r'(?:goal \w+|joint_trajectory message) refused', text)) + sum(
        int(n) for n in re.findall(r'refused .*\[(\d+) similar line\(s\) not logged before this one\]', text))
    result.executed = len(re.findall(r'(?:goal \w+|topic trajectory): \d+ points over', text))
    for line in re.findall(r'.*(?:callback failed|Traceback|internal error).*', text):
        result.escapes.append(f'node: {line.strip()[:200]}')
    result.alive = sim.alive()
    action.destroy()
    result.wall_s = time.monotonic() - began
    return result


# == command line =======================================================================================
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='CI sizes: 10 s load, 10 picks, 30 s of fuzz')
    parser.add_argument('--only', default='load,soak,faults,parameters,fuzz,hostile_planner,hostile_sim',
                        help='comma-separated sections')
    parser.add_argument('--publish-load', type=float, help=argparse.SUPPRESS)
    parser.add_argument('--rate', type=float, default=1000.0, help=argparse.SUPPRESS)
    parser.add_argument('--out', type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.publish_load is not None:
        return publish_load(args.publish_load, args.rate, args.out)
    sections = set(args.only.split(','))
    quick = args.quick
    mark = lambda problems: 'within bounds' if not problems else 'OUT OF BOUNDS: ' + '; '.join(problems)  # noqa: E731
    if sections & {'load', 'soak'}:
        print('== load held ==', flush=True)
    if 'load' in sections:
        with harness() as h:
            result = load(h, 10.0 if quick else 60.0)
        print(f'load ({mark(result.violations())}): {result.summary()}', flush=True)
    if 'soak' in sections:
        with harness() as h:
            result = soak(h, 10 if quick else 200)
        print(f'soak ({mark(result.violations())}): {result.summary()}', flush=True)
    if sections & {'faults', 'parameters'}:
        print('== faults survived ==', flush=True)
    if 'faults' in sections:
        for scenario in (sim_killed, planner_killed, reset_mid_run, slow_simulation):
            with harness() as h:
                print(scenario(h).summary(), flush=True)
        with tempfile.TemporaryDirectory(prefix='hardening-') as tmp:
            print(two_demos(Path(tmp)).summary(), flush=True)
    if 'parameters' in sections:
        with harness() as h:
            cases = parameter_refusals(h)
        refused = sum(c.ok for c in cases)
        print(f'out-of-range parameters at run time: {"pass" if refused == len(cases) else "FAIL"} ({refused} of '
              f'{len(cases)} refused with a reason, the value kept)')
        for case in cases:
            print(f'  {"ok " if case.ok else "BAD"} {case.node} {case.name} := {case.value!r}: '
                  f'{"refused" if case.refused else "ACCEPTED"} ({case.reason[:90]!r}); {case.before!r} -> '
                  f'{case.after!r}')
    if 'fuzz' in sections:
        print('== inputs tried ==', flush=True)
        with harness() as h:
            result = action_fuzz(h, 150 if quick else 1000, 30.0 if quick else 180.0)
        print(f'action fuzz: {result.inputs} inputs, {result.refused} refused with a reason, escapes '
              f'{len(result.escapes)}: {result.summary()}', flush=True)
        with harness() as h:
            slam = table_slam(h)
        print(f'goal into a table top (within the joint and speed limits): {slam["result"]} '
              f'({slam["error_string"][:70]!r}), highest z {slam["highest_z"]:.3f} m, peak joint speed '
              f'{slam["ratio"]} x arm.velocity_max', flush=True)
        with harness() as h:
            kick = sub_step_kick(h)
        print(f'goal shorter than a physics step (1 mrad in 2 ms): {kick["result"]}, peak joint speed '
              f'{kick["ratio"]} x arm.velocity_max ({"escape" if max(kick["ratio"]) > 1 else "within"})')
    if 'hostile_planner' in sections:
        print('== hostile input at planner_node ==', flush=True)
        import hostile_planner
        for name, scenario, size in (('joint states', hostile_planner.hostile_joint_states, 30 if quick else 200),
                                     ('parameter sets', hostile_planner.parameter_fuzz, 12 if quick else 100),
                                     ('pick races', hostile_planner.pick_races, 1 if quick else 3)):
            with harness() as h:
                result = scenario(h, size)
            print(f'{name} ({"held" if not result.problems else "FAILED"}): {result.summary()}', flush=True)
    if 'hostile_sim' in sections:       # goals at the limits, hostile scene files, damaged bags (hostile_sim.py)
        import hostile_sim
        hostile_sim.run(quick)
    return 0


if __name__ == '__main__':
    sys.exit(main())
