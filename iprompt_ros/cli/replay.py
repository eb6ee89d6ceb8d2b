"""``iprompt-replay BAG``: play a recorded run into the live ROS graph, or re-plan it offline.

Playing (as ``ros2 bag play``)
------------------------------
Every message of the bag (or of ``--topics``) is published on its recorded topic, with a publisher
of its recorded type and QoS (reliability, durability -- transient local where every recorded
publisher offered it --, history depth; volatile topics keep at least 1000 messages for resending),
at its recorded time: the gaps between log times, divided by ``--rate``, in the order the bag holds
them (a message logged earlier than the one before it goes out at once). The bytes
published are the recorded CDR itself; each is first checked to deserialise as its type, and one
that does not is skipped, counted and named in a one-line warning (exit status 1 at the end).
``--loop`` plays the bag again and again. ``--clock [HZ]`` publishes ``/clock`` at HZ (40)
wall-clock times per second holding the playback's position in the recorded time (the log times, as
``ros2 bag play --clock``); the recorded ``/clock`` is then not played. ``--start-paused`` waits
for the ``~/resume`` (or ``~/toggle_paused``) service (std_srvs/Trigger; ``~/pause`` too).
``--wait-for-subscribers S`` holds the start until every publisher has a subscriber (at most S
seconds), ``--delay S`` waits S seconds more; at the end the player waits (at most 3 s) for
reliable subscribers to acknowledge what it sent.

Re-planning (``--replan``, no ROS graph)
----------------------------------------
For every recorded ``planner_node/plan_report``: the detection pair it names (its
``detections_stamp``) among the recorded ``fruits/ripe`` and ``fruits/unripe``, the scene
planner_node builds of it, the plan from the recorded start with the planner's parameters
(``config/planner.yaml``, or ``--params FILE``, then ``--set NAME=VALUE``), compared with the
recorded ``planned_trajectory`` of that report (same header stamp; see
:func:`iprompt_ros.ros.decoding.match_by_stamp`). One line per plan: the largest
joint-position difference (rad, m for the z joint) and time difference (s); then the largest
overall. Exit status 0 when every compared plan is within ``--tolerance`` (rad) and
``--time-tolerance`` (s), 1 when one is not (or cannot be planned now) or when the bag lost a
plan's trajectory or detections (``missing``: published while their topic was recorded, yet not in
the bag, so that plan goes unchecked), 2 when nothing could be compared. Plans made before the
recording of what they need began are ``skipped``.

Errors (a missing, empty, truncated or non-MCAP file, not a ROS 2 bag, missing topics, and a
damaged file unless ``--allow-damaged``) are one line on stderr and exit status 2. With
``--allow-damaged`` the intact messages are played or re-planned, and what was lost is printed
first.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any, Sequence

import yaml

from iprompt_ros.analysis.regression import ReplanSettings, replan
from iprompt_ros.bag import BagError, BagInfo, TopicInfo, iter_raw_messages
from iprompt_ros.cli import run_command
from iprompt_ros.cli.arguments import MAX_WAIT_S, ArgumentParser, finite_float
from iprompt_ros.errors import IPrompError, printable
from iprompt_ros.graph import spin_for, spin_until
from iprompt_ros.ros.decoding import (DecodeError, ReplayError, damage_warnings, decode,
                                      load_class, load_recording, open_bag, stamp_text)

PROG = 'iprompt-replay'
DEFAULT_CLOCK_HZ = 40.0                  # ros2 bag play --clock's default
VOLATILE_DEPTH = 1000                    # publisher history of volatile topics (see playback_qos)
# s, for reliable subscribers to acknowledge the last messages
ACK_TIMEOUT = 3.0
REPLAN_ROLES = ('ripe', 'unripe', 'plan_report', 'trajectory')


def _error(message: str, status: int = 2) -> int:
    print(printable(f'{PROG}: {message}'), file=sys.stderr)
    return status


# ------------------------------------------------------------------------------------------ replan

def _set_value(text: str) -> tuple[str, Any]:
    name, sep, value = text.partition('=')
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f'{text!r} is not NAME=VALUE')
    try:
        return name.strip(), yaml.safe_load(value)
    except yaml.YAMLError:
        raise argparse.ArgumentTypeError(f'{text!r}: the value is not YAML') from None


def _number(value: float) -> str:
    return '-' if math.isnan(value) else ('inf' if math.isinf(value) else f'{value:.3g}')


def run_replan(args: argparse.Namespace) -> int:
    settings = ReplanSettings.load(args.params, dict(args.set or []))
    info = open_bag(args.bag, allow_damaged=args.allow_damaged)
    for warning in damage_warnings(info):
        print(printable(f'{PROG}: warning: {warning}'), file=sys.stderr)
    recording = load_recording(args.bag, REPLAN_ROLES, info)
    for warning in recording.warnings:
        print(printable(f'{PROG}: warning: {warning}'), file=sys.stderr)
    recording.require(*REPLAN_ROLES, purpose='re-planning')
    results = replan(recording, settings, args.tolerance, args.time_tolerance)
    source = args.params or 'config/planner.yaml'
    print(f'{info.directory}: {len(results)} plan report(s); re-planning with {source}'
          f'{" and " + ", ".join(f"{k}={v}" for k, v in args.set) if args.set else ""} '
          f'(tolerance {args.tolerance:g} rad, {args.time_tolerance:g} s)')
    compared = [r for r in results if r.status not in ('skipped', 'missing')]
    missing = [r for r in results if r.status == 'missing']
    for result in results:
        if args.quiet and result.status == 'ok':
            continue
        plan = result.plan
        detections = stamp_text(plan.detections_ns) if plan.detections_ns is not None else '-'
        # the target and the reasons are the bag's: printed escaped, one line a plan
        head = (f'plan {plan.number:4d}  stamp {stamp_text(plan.stamp_ns)}  {plan.target or "?"}  '
                f'detections {detections}')
        if result.status in ('skipped', 'missing'):
            print(printable(f'{head}  {result.status}: {result.reason}'))
        else:
            print(printable(
                f'{head}  |dq| {_number(result.joint_difference)} rad  |dt| '
                f'{_number(result.time_difference)} s  '
                f'{result.status}{": " + result.reason if result.reason else ""}'
            ))
    skipped = len(results) - len(compared) - len(missing)
    if not compared and not missing:
        reasons = sorted({r.reason for r in results})
        return _error(f'{info.directory}: no recorded plan could be re-planned'
                      f'{" (" + "; ".join(reasons) + ")" if reasons else ""}')
    bad = [r for r in compared if r.status != 'ok']
    # A plan the recording lost is not checked: the regression test cannot pass on it.
    problems = ([f'{len(bad)} plan(s) differ'] if bad else []) + \
        ([f'{len(missing)} plan(s) not checkable: the bag lost their data'] if missing else [])
    verdict = 'PASS' if not problems else f'FAIL ({"; ".join(problems)})'
    if compared:
        worst_q = max(compared, key=lambda r: r.joint_difference)
        worst_t = max(compared, key=lambda r: r.time_difference)
        largest = (
            f'largest |dq| {_number(worst_q.joint_difference)} (plan {worst_q.plan.number}), '
            f'largest |dt| {_number(worst_t.time_difference)} s (plan {worst_t.plan.number})'
        )
    else:
        largest = 'nothing compared'
    print(
        f'{len(compared)} re-planned, {len(missing)} missing, {skipped} skipped; {largest}: '
        f'{verdict}'
    )
    return 1 if problems else 0


# -------------------------------------------------------------------------------------------- play

def playback_qos(topic: TopicInfo, volatile_depth: int = VOLATILE_DEPTH):
    """Return the QoS of the publisher of a recorded topic.

    It is reliable and transient local when every recorded publisher offered them (else best effort
    / volatile, which every subscriber matches), keep-last with the largest recorded depth (10 when
    none is recorded). A transient-local topic keeps that depth: it is what a late subscriber
    receives. A volatile one keeps at least ``volatile_depth`` messages: there the depth is only
    the publisher's buffer for resending to reliable subscribers, and a playback's bursts (or a
    loaded machine) overrun the recorded 10 long before a subscriber acknowledges.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    profiles = topic.offered_qos_profiles
    reliable = not profiles or all(p['reliability'] == 'reliable' for p in profiles)
    latched = bool(profiles) and all(p['durability'] == 'transient_local' for p in profiles)
    depth = (
        max((int(p['depth']) for p in profiles if p['history'] == 'keep_last'), default=0) or 10
    )
    if not latched:
        depth = max(depth, volatile_depth)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _selected(info: BagInfo, wanted: Sequence[str] | None, clock: bool) -> list[TopicInfo]:
    topics = list(info.topics)
    if wanted:
        names = {('/' + w.lstrip('/')) for w in wanted}
        missing = sorted(names - {t.name for t in topics})
        for name in missing:
            print(printable(f'{PROG}: warning: {name} is not in the bag'), file=sys.stderr)
        topics = [t for t in topics if t.name in names]
        if not topics:
            raise ReplayError(
                f'{info.directory}: none of the topics {", ".join(sorted(names))} is in the bag'
            )
    if clock and any(t.name == '/clock' for t in topics):
        print(f'{PROG}: --clock: the recorded /clock is not played', file=sys.stderr)
        topics = [t for t in topics if t.name != '/clock']
    return topics


class Player:
    """Publishes a bag's messages at their recorded times.

    It serves pause / resume services and, optionally, /clock.
    """

    def __init__(
        self,
        info: BagInfo,
        topics: Sequence[TopicInfo],
        rate: float,
        clock_hz: float | None,
        paused: bool,
    ) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_srvs.srv import Trigger

        self.node = rclpy.create_node('iprompt_replay')
        self.info = info
        self.rate = rate
        self.publishers: dict[str, Any] = {}
        self.classes: dict[str, type] = {}
        self.published: dict[str, int] = {}
        self.skipped: dict[str, int] = {}
        for topic in topics:
            try:
                self.classes[topic.name] = load_class(topic.type)
            except DecodeError as exc:
                print(printable(f'{PROG}: warning: {topic.name}: {exc}: not played'),
                      file=sys.stderr)
                self.skipped[topic.name] = topic.message_count
                continue
            self.publishers[topic.name] = self.node.create_publisher(
                self.classes[topic.name], topic.name, playback_qos(topic)
            )
            self.published[topic.name] = 0
        self._clock_pub = None
        self._clock_timer = None
        if clock_hz:
            self._clock_type = Clock
            self._clock_pub = self.node.create_publisher(
                Clock, '/clock', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
            )
            self._clock_timer = self.node.create_timer(1.0 / clock_hz, self._publish_clock)
        self.node.create_service(Trigger, '~/pause', self._on_pause)
        self.node.create_service(Trigger, '~/resume', self._on_resume)
        self.node.create_service(Trigger, '~/toggle_paused', self._on_toggle)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._paused_at: float | None = time.monotonic() if paused else None
        self._wall_start = time.monotonic()
        self._bag_start = info.start_ns
        self._playing = False

    # -- time ------------------------------------------------------------------------------------
    def _restart(self) -> None:
        """Position 0: the bag's first log time is now."""
        now = time.monotonic()
        self._wall_start = now
        if self._paused_at is not None:
            self._paused_at = now

    def bag_time_ns(self) -> int:
        """Where the playback is in the recorded time (log time, ns).

        It is the bag's start until playing starts, its end once the last message is out.
        """
        if not self._playing:
            return self._bag_start
        now = self._paused_at if self._paused_at is not None else time.monotonic()
        position = self._bag_start + int(max(0.0, now - self._wall_start) * self.rate * 1e9)
        return min(position, self.info.end_ns)

    def _due(self, log_time_ns: int) -> float:
        return self._wall_start + (log_time_ns - self._bag_start) / 1e9 / self.rate

    def _keep_clock(self) -> None:
        """Publish /clock when its timer is due while a burst of messages holds the executor."""
        timer = self._clock_timer
        if timer is not None and (timer.time_until_next_call() or 0) <= 0:
            timer.reset()
            self._publish_clock()

    def _publish_clock(self) -> None:
        from builtin_interfaces.msg import Time

        sec, nsec = divmod(self.bag_time_ns(), 1_000_000_000)
        self._clock_pub.publish(self._clock_type(clock=Time(sec=sec, nanosec=nsec)))

    # -- services ---------------------------------------------------------------------------------
    def pause(self) -> None:
        if self._paused_at is None:
            self._paused_at = time.monotonic()

    def resume(self) -> None:
        if self._paused_at is not None:
            self._wall_start += time.monotonic() - self._paused_at
            self._paused_at = None

    def _on_pause(self, request, response):
        self.pause()
        response.success, response.message = True, 'paused'
        return response

    def _on_resume(self, request, response):
        self.resume()
        response.success, response.message = True, 'playing'
        return response

    def _on_toggle(self, request, response):
        (self.resume if self._paused_at is not None else self.pause)()
        response.success, response.message = (
            True,
            'paused' if self._paused_at is not None else 'playing',
        )
        return response

    # -- playing ----------------------------------------------------------------------------------
    def spin_for(self, seconds: float) -> None:
        spin_for(self.executor, seconds, period=0.05)

    def wait_for_subscribers(self, timeout: float) -> bool:
        publishers = list(self.publishers.values()) + (
            [self._clock_pub] if self._clock_pub else []
        )
        return spin_until(
            self.executor,
            lambda: all(p.get_subscription_count() > 0 for p in publishers),
            timeout,
            period=0.02,
        )

    def play_once(self) -> None:
        """Every selected message of the bag once, at its time."""
        self._restart()
        self._playing = True
        if self._clock_pub is not None:
            self._publish_clock()
        for index, raw in enumerate(iter_raw_messages(self.info.file)):
            publisher = self.publishers.get(raw.topic)
            if publisher is None:
                continue
            while True:
                if self._paused_at is not None:
                    self.executor.spin_once(timeout_sec=0.05)
                    continue
                left = self._due(raw.log_time_ns) - time.monotonic()
                if left <= 0:
                    break
                self.executor.spin_once(timeout_sec=min(left, 0.05))
            self._keep_clock()
            data = bytes(raw.data)
            try:
                decode(raw.type, data, self.classes[raw.topic])
            except DecodeError as exc:
                count = self.skipped.get(raw.topic, 0) + 1
                self.skipped[raw.topic] = count
                if count <= 5:
                    print(printable(
                        f'{PROG}: warning: {raw.topic}: message {index} skipped: {exc}'
                        + ('; further ones are only counted' if count == 5 else '')),
                        file=sys.stderr,
                    )
                continue
            publisher.publish(data)
            self.published[raw.topic] += 1

    def finish(self) -> None:
        """Give reliable subscribers time to acknowledge the last messages."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + ACK_TIMEOUT
        for publisher in self.publishers.values():
            left = deadline - time.monotonic()
            if left <= 0:
                break
            publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def run_play(args: argparse.Namespace) -> int:
    info = open_bag(args.bag, allow_damaged=args.allow_damaged)
    for warning in damage_warnings(info):
        print(printable(f'{PROG}: warning: {warning}'), file=sys.stderr)
    clock_hz = args.clock
    topics = _selected(info, args.topics, clock_hz is not None)
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    player = None
    interrupted = False
    started = time.monotonic()
    elapsed = None
    loops = 0
    try:
        player = Player(info, topics, args.rate, clock_hz, args.start_paused)
        total = sum(t.message_count for t in topics)
        print(
            f'{info.directory}: playing {total} message(s) on {len(topics)} topic(s) over '
            f'{info.duration_ns / 1e9 / args.rate:.2f} s (rate {args.rate:g})'
            f'{", /clock at " + format(clock_hz, "g") + " Hz" if clock_hz else ""}'
            f'{", looping" if args.loop else ""}'
            f'{", paused: call ~/resume" if args.start_paused else ""}',
            flush=True,
        )
        if args.wait_for_subscribers:
            if not player.wait_for_subscribers(args.wait_for_subscribers):
                print(f'{PROG}: warning: not every topic has a subscriber after '
                      f'{args.wait_for_subscribers:g} s; playing anyway', file=sys.stderr)
        player.spin_for(args.delay)
        started = time.monotonic()
        while True:
            player.play_once()
            loops += 1
            if not args.loop:
                break
        elapsed = time.monotonic() - started
        player.finish()
    except (KeyboardInterrupt, ExternalShutdownException):
        interrupted = True
    except Exception:  # noqa: BLE001 - a publish racing Ctrl-C fails on the shut-down context
        if rclpy.ok():
            raise
        interrupted = True
    finally:
        if player is not None:
            player.close()
        rclpy.try_shutdown()
    published = sum(player.published.values()) if player else 0
    skipped = sum(player.skipped.values()) if player else 0
    print(
        f'{"interrupted: " if interrupted else ""}published {published} message(s) in '
        f'{time.monotonic() - started if elapsed is None else elapsed:.2f} s ({loops} pass(es))'
        + (
            f'; {skipped} skipped: '
            + ', '.join(f'{t} {n}' for t, n in player.skipped.items() if n)
            if skipped
            else ''
        )
    )
    return 1 if skipped else 0


# -------------------------------------------------------------------------------------------- main

#: Bounds of --rate: a playback slower than a thousandth waits past a day between messages of a
#: 100 s bag; one faster than a thousand times outruns any subscriber.
MIN_RATE, MAX_RATE = 1e-3, 1e3
#: Bounds of --clock (Hz): a /clock tick a thousand seconds apart is no clock; ROS timers do not
#: keep pace above 10 kHz (a timer's period must also fit rcl's nanoseconds).
MIN_CLOCK_HZ, MAX_CLOCK_HZ = 1e-3, 1e4


def parser() -> argparse.ArgumentParser:
    """Return the command line's parser: every number bounded, a refusal in one line."""
    p = ArgumentParser(
        prog=PROG,
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='Exit status: 0 done, 1 messages skipped / plans differ, 2 bad input.',
    )
    p.add_argument('bag', help='bag directory or .mcap file')
    p.add_argument(
        '--allow-damaged',
        action='store_true',
        help='play or re-plan the intact part of a damaged bag (what was lost is printed)',
    )
    play = p.add_argument_group('playing')
    play.add_argument(
        '-r', '--rate', type=finite_float(MIN_RATE, MAX_RATE), default=1.0,
        help=f'playback speed factor, {MIN_RATE:g} to {MAX_RATE:g} (default 1)'
    )
    play.add_argument('--topics', nargs='+', metavar='TOPIC', help='play only these topics')
    play.add_argument('-l', '--loop', action='store_true', help='play the bag again and again')
    play.add_argument(
        '--clock',
        type=finite_float(MIN_CLOCK_HZ, MAX_CLOCK_HZ),
        nargs='?',
        const=DEFAULT_CLOCK_HZ,
        metavar='HZ',
        help='publish /clock from the recorded time, HZ times per second (default '
             f'{DEFAULT_CLOCK_HZ:g})',
    )
    play.add_argument('--start-paused', action='store_true', help='wait for the ~/resume service')
    play.add_argument(
        '--wait-for-subscribers',
        type=finite_float(0.0, MAX_WAIT_S),
        default=0.0,
        metavar='S',
        help='before playing, wait up to S seconds until every publisher has a subscriber',
    )
    play.add_argument('-d', '--delay', type=finite_float(0.0, MAX_WAIT_S), default=0.0,
                      metavar='S', help='wait S seconds before playing (after discovery)')
    again = p.add_argument_group('re-planning')
    again.add_argument(
        '--replan', action='store_true', help='re-plan every recorded plan offline and compare'
    )
    again.add_argument('--tolerance', type=finite_float(0.0), default=1e-6, metavar='RAD',
                       help='largest joint-position difference accepted (default 1e-6)')
    again.add_argument('--time-tolerance', type=finite_float(0.0), default=1e-6, metavar='S',
                       help='largest time_from_start difference accepted (default 1e-6 s)')
    again.add_argument(
        '--params', help='planner parameter file (default: the bundled config/planner.yaml)'
    )
    again.add_argument(
        '--set',
        type=_set_value,
        action='append',
        metavar='NAME=VALUE',
        help='override a parameter, e.g. sip.pushing=false or table_top_z=0.45 (repeatable)',
    )
    again.add_argument(
        '-q', '--quiet', action='store_true', help='print only the plans that are not ok'
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    return run_command(PROG, args.bag, lambda: run_replan(args) if args.replan else run_play(args),
                       (ReplayError, BagError, IPrompError))


if __name__ == '__main__':
    sys.exit(main())
