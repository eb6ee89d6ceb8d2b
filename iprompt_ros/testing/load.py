"""Load: 1 kHz detection pairs from another process at a ``planner_node`` subprocess.

The planner keeps only the latest pair (depth-1 QoS), so the plans it publishes come from recent
pairs: every pair's header stamp is its wall time of publishing, and the plan report's
``detections_stamp`` says which pair a plan came from. Figures: rate sent, plans published, drops,
plan_time_s p50/p99 (plan reports), staleness of each plan (plan stamp - pair stamp, and how many
newer pairs had been sent by then), publish -> trajectory receive latency p50/p99, and the
planner's resident memory growth (VmRSS).

The publisher is this module run as a process: ``python -m iprompt_ros.testing.load SECONDS RATE
OUT``.
"""

from __future__ import annotations

import math
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iprompt_ros.graph import Harness, node_argv, spin_until
from iprompt_ros.testing.messages import (deserialize, draining_subscription, header_stamp_ns,
                                          stamp_ns)
from iprompt_ros.testing.system import PLANNER, plannable_clusters, rss_bytes

# -- bounds (the tests assert them; the bench prints against them) --------------------------------
#: Plan latency under the 1 kHz load (s): p99 of plan_time_s, and p50 of publish -> trajectory
#: received.
LATENCY_P99 = 0.010
#: A plan is "recent" if it is published within this long of its pair being sent (s). Checked at
#: p99, and no more than STALE_RUN plans in a row may be older: a machine shared with other jobs
#: can stall the planner for a moment (seen: 300 ms once), after which a latest-only planner's next
#: plan is fresh again, while a queue would hand out every pair of the stall, one stale plan after
#: another (hundreds at 1 kHz).
STALENESS_MAX = 0.050
STALE_RUN = 3
#: Resident memory the planner may gain over the load run (bytes).
LOAD_RSS_GROWTH = 20 * 2 ** 20


def percentile(values, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else math.nan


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
    # pairs sent after the planned one, by the time its plan came out
    behind: list[int]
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
        """Most consecutive plans (in publishing order) older than STALENESS_MAX."""
        longest = run = 0
        for age in self.staleness:
            run = run + 1 if age > STALENESS_MAX else 0
            longest = max(longest, run)
        return longest

    def violations(self, timed: bool = True) -> list[str]:
        """Return the bounds this run broke (empty: the planner held the load).

        ``timed=False`` leaves out the bounds on how fast the planner is (plan time, latency,
        staleness at p99, the share of pairs planned), which a machine busy with other work breaks
        for no fault of the planner's: the tests check the rest, the bench all.
        """
        out = []
        if not self.planner_alive:
            out.append('planner_node died')
        if self.rate_sent < 0.9 * self.rate_asked:
            out.append(f'the publisher reached only {self.rate_sent:.0f} Hz')
        if not self.trajectories or (timed and self.planned < 0.1 * self.sent):
            out.append(f'only {self.planned} of {self.sent} pairs planned')
        stale = timed and percentile(self.staleness, 99) > STALENESS_MAX
        if stale or self.stale_run > STALE_RUN:
            out.append(
                f'plans from old pairs: staleness p99 {percentile(self.staleness, 99) * 1e3:.1f} '
                f'ms, {self.stale_run} in a row older than {STALENESS_MAX * 1e3:g} ms (a queue)'
            )
        if timed and percentile(self.plan_time, 99) >= LATENCY_P99:
            out.append(f'plan_time p99 {percentile(self.plan_time, 99) * 1e3:.2f} ms')
        if timed and percentile(self.latency, 50) >= LATENCY_P99:
            out.append(f'pair -> trajectory p50 {percentile(self.latency, 50) * 1e3:.2f} ms')
        if self.rss_growth >= LOAD_RSS_GROWTH:
            out.append(f'RSS grew {self.rss_growth / 2 ** 20:.1f} MB')
        return out

    def summary(self) -> str:
        ms = lambda v: f'{v * 1e3:.2f}'  # noqa: E731
        return (
            f'{self.sent} pairs in {self.seconds:g} s ({self.rate_sent:.0f} Hz of '
            f'{self.rate_asked:g} asked); '
            f'{self.planned} planned, {self.drop_rate:.1%} dropped (superseded by newer pairs); '
            f'plan_time p50 {ms(percentile(self.plan_time, 50))} ms p99 '
            f'{ms(percentile(self.plan_time, 99))} '
            f'ms; pair -> trajectory received p50 {ms(percentile(self.latency, 50))} ms p99 '
            f'{ms(percentile(self.latency, 99))} ms; staleness p99 '
            f'{ms(percentile(self.staleness, 99))} ms '
            f'max {ms(max(self.staleness, default=math.nan))} ms ({self.stale_run} in a row over '
            f'{STALENESS_MAX * 1e3:g} ms), newer pairs waiting p99 '
            f'{percentile(self.behind, 99):.0f} max {max(self.behind, default=0)}; planner RSS '
            f'{self.rss_start / 2 ** 20:.1f} -> max {self.rss_max / 2 ** 20:.1f} MB '
            f'(+{self.rss_growth / 2 ** 20:.1f} MB)'
        )


def load_pairs(count: int = 16):
    """Return detection pairs of ``count`` plannable random clusters.

    The pairs are PoseArrays, their stamps set when sent.
    """
    from iprompt_ros.ros.conversions import pose_arrays_from_scene

    return [
        pose_arrays_from_scene(scene) for _, scene in plannable_clusters(count, first_seed=1000)
    ]


def publish_load(seconds: float, rate: float, out: Path) -> int:
    """Return the load publisher (a process of its own).

    It publishes pairs at ``rate`` for ``seconds`` and writes their stamps to ``out``. Each pair's
    header stamp is the wall time (ns) it was published at; ripe and unripe share it.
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
    spin_until(None, lambda: ripe_pub.get_subscription_count() >= 1
               and unripe_pub.get_subscription_count() >= 1, 30.0)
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
    """1 kHz detection pairs at a planner_node subprocess for ``seconds``.

    See the module docstring.
    """
    from iprompt_msgs.msg import PlanReport
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import JointTrajectory

    planner = h.start('planner_node', node_argv(PLANNER))
    reports: list[tuple[int, bytes]] = []
    trajectories: list[tuple[int, int]] = []
    deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    # Raw, and every wake-up drains what has arrived: this process must not be what delays the
    # figures. Receive times are the middleware's (message info ``received_timestamp``, system
    # clock, ns).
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
        publisher = h.start(
            'load_publisher', [sys.executable, '-m', __name__, str(seconds), str(rate), str(out)]
        )
        next_sample = [time.monotonic()]

        def sample() -> None:
            if time.monotonic() >= next_sample[0] and planner.alive():
                rss.append(rss_bytes(planner.pid))
                next_sample[0] += 0.2

        spin_until(
            h.executor, lambda: not publisher.alive(), seconds + 60.0, period=0.005, between=sample
        )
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
            # not this run's pair: only a participant that is not ours could have sent it
            continue
        plan_stamp = stamp_ns(report.header.stamp)
        pairs_planned.add(pair)
        pair_of_plan[plan_stamp] = pair
        plan_time.append(report.plan_time)
        staleness.append((plan_stamp - pair) * 1e-9)
        behind.append(
            int(
                np.searchsorted(stamps, plan_stamp, 'right')
                - np.searchsorted(stamps, pair, 'right')
            )
        )
    latency = [
        (received - pair_of_plan[stamp]) * 1e-9
        for received, stamp in trajectories
        if stamp in pair_of_plan
    ]
    return LoadResult(
        seconds=seconds,
        rate_asked=rate,
        sent=len(stamps),
        rate_sent=len(stamps) / elapsed,
        planned=len(pairs_planned),
        trajectories=len(trajectories),
        plan_time=plan_time,
        staleness=staleness,
        behind=behind,
        latency=latency,
        rss_start=rss_start,
        rss_max=max(rss),
        rss_end=rss[-1],
        planner_alive=alive,
    )


if __name__ == '__main__':
    sys.exit(publish_load(float(sys.argv[1]), float(sys.argv[2]), Path(sys.argv[3])))
