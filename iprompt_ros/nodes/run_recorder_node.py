"""``run_recorder_node``: records a run's topics into a rosbag2-compatible MCAP bag.

It does so without rosbag2.

Interface
---------
Subscribes
    Every topic of ``topics`` once a publisher of it appears (checked every ``discovery_period``),
    with the type the graph reports, as raw CDR (``raw=True``: the bag holds exactly the bytes on
    the wire). The subscription is reliable if every publisher offers reliable, else best effort,
    and transient local if every publisher offers it, so latched topics (``planned_trajectory``)
    are caught.
One type per topic
    As rosbag2 does (:mod:`iprompt_ros.bag.format`, "One type per topic"), a topic is recorded with
    the type it was first subscribed as; a topic the graph shows with several types at discovery
    is not recorded. Neither is silent: a publisher of another type on a recorded topic is named
    in a warning, its messages are taken by a subscription of their own type that only counts
    them, and the bag's custom_data ``not_recorded`` lists each (topic, type) refused with its
    count and the reason (``iprompt-bag info`` prints it, ``iprompt-report`` warns of it). That
    subscription takes its queue in batches and counts its sequence gaps as refused, as below.
Losses
    Each callback takes what its subscription's queue holds (``TAKE_BATCH``), so a burst does not
    outrun a queue of ``queue_depth`` (6,000 at once: all recorded at the default 1,000). What a
    queue drops all the same (a KEEP_LAST history overwrites its oldest, and rmw_fastrtps raises
    no message_lost event for it) shows as gaps in the publishers' sequence numbers
    (:mod:`iprompt_ros.bag.sequences`): logged, and counted per topic in custom_data
    ``not_recorded``. A disk that refuses bytes is logged; what it refused waits in memory and is
    counted as written only once in the file (:mod:`iprompt_ros.bag.writer`, "A full disk").
Writes
    ``<output>/<bag_name>/<bag_name>_0.mcap`` and ``metadata.yaml`` (rosbag2 Jazzy layout, see
    :mod:`iprompt_ros.bag`), with the publishers' offered QoS and type hashes. The log
    time of a message is its receive time (wall clock, ns, as rosbag2 does), or, with
    ``use_sim_time`` (``ros2 bag record --use-sim-time``), the node's clock: the simulation's,
    the clock the messages' headers are stamped on (0 before the first /clock). Its publish time
    is the publisher's source timestamp.
Stops
    On SIGINT or SIGTERM: first every message published before the signal that reaches the
    recorder is written (the subscriptions are drained until none published before it came for
    ``DRAIN_QUIET`` s, ``DRAIN_REPAIR`` s when messages were lost near the stop, at most
    ``DRAIN_LIMIT`` s), then the last chunk, the summary and metadata.yaml, and the bag's path is
    logged. After a SIGKILL, ``iprompt-bag recover`` makes the bag readable again; at most the
    chunk being filled (bounded by ``chunk_size`` and ``flush_period``) is lost.
Parameters (read only, fixed at start)
    ``topics``, ``output``, ``bag_name``, ``discovery_period``, ``chunk_size``, ``flush_period``,
    ``metadata_period``, ``compression``, ``queue_depth``; see their descriptions
    (``ros2 param describe``).
"""

from __future__ import annotations

import functools
import signal
import sys
import threading
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.signals import SignalHandlerOptions
from rclpy.topic_endpoint_info import TopicEndpointInfo

from iprompt_ros.bag import NOT_RECORDED_KEY, BagError, BagWriter, definitions, qos_profile
from iprompt_ros.bag.definitions import message_class
from iprompt_ros.bag.reader import not_recorded_summary
from iprompt_ros.bag.params import RECORDER_NODE, RecorderParams
from iprompt_ros.bag.sequences import SequenceWatch
from iprompt_ros.errors import ParameterError
from iprompt_ros.ros.callbacks import CallbackGuard, ThrottledLog
from iprompt_ros.ros.declare import declare_parameters, parameter_values, reader

#: The topics recorded unless ``topics`` says otherwise (config/run_recorder.yaml).
DEFAULT_TOPICS = list(RecorderParams.default().topics)
STAMP_FORMAT = '%Y_%m_%d-%H_%M_%S'           # rosbag2's directory stamp
#: At a stop, the subscriptions are served until no message published before the signal came for
#: DRAIN_QUIET s (at most DRAIN_LIMIT s): what arrived just before it (a demo's last pick report,
#: or thousands of a burst on a loaded machine: 6,000 took over 5 s in CI) is still in their
#: queues. Messages published after the signal do not hold the stop up.
DRAIN_QUIET = 0.3
DRAIN_LIMIT = 60.0
#: The drain's quiet after losses near the stop (s): a reliable writer resends what a reader
#: missed when its heartbeat asks the reader what it lacks, every 3 s by Fast DDS's default
#: (WriterTimes.heartbeat_period); a gap is seen only once a later message is taken.
DRAIN_REPAIR = 3.5
#: Messages a subscription's callback takes from its queue itself after the one it was given.
#: The executor spends far longer per message than taking and writing it (6,000 in a burst to a
#: depth of 1,000: 2,129 taken one per executor turn, all 6,000 taken this way), and a full
#: KEEP_LAST queue drops its oldest without a word. Bounded, so that timers and the other topics
#: get their turns.
TAKE_BATCH = 1000
#: Shortest time (s) between two lines on one topic's losses.
LOST_LOG_PERIOD = 5.0


def offered_qos(endpoint: TopicEndpointInfo) -> dict[str, Any]:
    """Return a publisher's QoS as rosbag2 writes it into ``offered_qos_profiles``."""
    q = endpoint.qos_profile
    return qos_profile(history=int(q.history), depth=int(q.depth), reliability=int(q.reliability),
                       durability=int(q.durability), deadline_ns=q.deadline.nanoseconds,
                       lifespan_ns=q.lifespan.nanoseconds, liveliness=int(q.liveliness),
                       liveliness_lease_duration_ns=q.liveliness_lease_duration.nanoseconds,
                       avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions))


def subscription_qos(publishers: list[TopicEndpointInfo], depth: int) -> QoSProfile:
    """Return a QoS compatible with every publisher (rosbag2's ``adapt_request_to_offers``)."""
    reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
    latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        liveliness=LivelinessPolicy.AUTOMATIC,
    )


class Counters:
    """Subscriptions that only count what they take, in a DDS participant of their own.

    A participant holds one type per topic name: rmw_fastrtps refuses a second subscription of
    another type ("create_subscription() called for existing topic name ... with incompatible
    type"), so the recorder's own node cannot take the messages of a topic's new type. Its own
    context (and participant) is made on first use and spun in a thread of its own.
    """

    def __init__(self, domain_id: int, namespace: str) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('run_recorder_counter', context=self.context,
                                      namespace=namespace, use_global_arguments=False,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name='run_recorder_counter',
                                        daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.1)
        except (ExternalShutdownException, RuntimeError):
            pass        # closed under it: nothing more to count

    def subscribe(self, message_type: type, topic: str, callback: Any, qos: QoSProfile) -> Any:
        return self.node.create_subscription(message_type, topic, callback, qos, raw=True)

    def close(self) -> None:
        self.context.try_shutdown()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()


class RunRecorderNode(Node):
    """Subscribes to the run's topics as they appear and writes every message into one bag."""

    def __init__(self) -> None:
        super().__init__('run_recorder_node')
        declare_parameters(self, RECORDER_NODE)   # iprompt_ros/bag/params.py
        settings = RecorderParams.from_flat(parameter_values(self, RECORDER_NODE.names()))
        compression = settings.compression
        stamp = datetime.now().strftime(STAMP_FORMAT)
        bag_name = settings.bag_name.replace('{stamp}', stamp) or f'rosbag2_{stamp}'
        if '/' in bag_name or bag_name in ('.', '..'):
            raise BagError(f'parameter bag_name: {bag_name!r} is not a directory name')
        output = Path(settings.output.replace('{stamp}', stamp)).expanduser()
        self._use_sim_time = bool(reader(self)('use_sim_time'))
        self._depth = settings.queue_depth
        self._writer = BagWriter(output / bag_name, chunk_size=settings.chunk_size,
                                 compression=None if compression == 'none' else compression,
                                 flush_period=settings.flush_period,
                                 metadata_period=settings.metadata_period,
                                 custom_data={'recorder': 'iprompt_ros run_recorder_node'})
        self._wanted: list[str] = []
        for name in settings.topics:
            try:
                resolved = self.resolve_topic_name(name)
            except Exception as exc:  # noqa: BLE001 - rclpy raises several types for bad names
                self.get_logger().error(f'topic {name!r} rejected: not a valid topic name ({exc})')
                continue
            if resolved not in self._wanted:
                self._wanted.append(resolved)
        self._subscriptions_by_topic: dict[str, Any] = {}
        self._recorded_types: dict[str, str] = {}          # topic -> its type in the bag
        # (topic, type) refused -> the subscription counting its messages (None: not counted)
        self._refused: dict[tuple[str, str], Any] = {}
        # the refused types' writers, as for the recorded topics: their queues drop silently too
        self._refused_sequences: dict[tuple[str, str], SequenceWatch] = {}
        self._refused_writers: dict[tuple[str, str], int] = {}
        self._counters: Counters | None = None
        self._count_lock = threading.Lock()         # the counters' thread takes messages too
        #: set by :func:`drain`: the stop (system clock, ns), and the messages taken since that
        #: were published before it (the backlog the stop waits for)
        self.stopping_at: int | None = None
        self.backlog = 0
        #: when a loss (a sequence gap) was last found (monotonic s)
        self.lost_at = float('-inf')
        self._given_up: set[str] = set()
        self._sequences: dict[str, SequenceWatch] = {}     # recorded topic -> its writers
        self._lost_logged: dict[str, float] = {}           # topic -> when its loss was logged
        self._writers: dict[str, int] = {}                 # recorded topic -> publisher count
        # an error inside a callback is logged and counted; the recorder keeps recording
        self._guard = CallbackGuard(ThrottledLog(self.get_logger(), period=5.0))
        # On the steady clock: with use_sim_time the node's clock stands still before the first
        # /clock and while a synchronous simulation waits, and discovery must go on meanwhile.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery_timer = self.create_timer(settings.discovery_period,
                                                  self._guard(self._discover), clock=steady)
        self._poll_timer = self.create_timer(0.1, self._guard(self._poll), clock=steady)
        self.get_logger().info(
            f'recording {len(self._wanted)} topic(s) into {self._writer.directory.resolve()}'
        )
        self._discover()

    # -- discovery --------------------------------------------------------------------------------
    @property
    def bag_directory(self) -> Path:
        return self._writer.directory

    def _discover(self) -> None:
        missing = [
            t
            for t in self._wanted
            if t not in self._subscriptions_by_topic and t not in self._given_up
        ]
        if not missing and not self._recorded_types:
            return
        graph = dict(self.get_topic_names_and_types())
        for topic in self._recorded_types:
            self._writers[topic] = self.count_publishers(topic)
        for topic in missing:
            types = graph.get(topic)
            if not types:
                continue
            if len(types) > 1:
                self._give_up(topic, f'published with several types ({", ".join(types)}); a '
                              'rosbag2 bag records one type per topic', ' | '.join(types))
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if publishers:      # a topic only subscribed to offers no QoS (and no data) yet
                self._subscribe(topic, types[0], publishers)
        self._watch_types(graph)

    def _watch_types(self, graph: dict[str, list[str]]) -> None:
        """Refuse, out loud, the publishers of a recorded topic that offer another type.

        Their messages never reach the subscription of the recorded type (DDS matches a reader
        with writers of its own type only), so without this they would be lost unseen.
        """
        for topic, recorded in self._recorded_types.items():
            new = [t for t in graph.get(topic, ())
                   if t != recorded and (topic, t) not in self._refused]
            if not new:
                continue
            # a foreign type may come from a subscription alone: only publishers send anything
            publishers: dict[str, list[TopicEndpointInfo]] = {}
            for endpoint in self.get_publishers_info_by_topic(topic):
                if endpoint.topic_type in new:
                    publishers.setdefault(endpoint.topic_type, []).append(endpoint)
            for type_name, offering in sorted(publishers.items()):
                self._refuse_type(topic, type_name, recorded, offering)

    def _refuse_type(self, topic: str, type_name: str, recorded: str,
                     publishers: list[TopicEndpointInfo]) -> None:
        reason = (f'published as {type_name} after {topic} was recorded as {recorded}; a rosbag2 '
                  f'bag records one type per topic')
        try:
            message_type = message_class(type_name)
        except (ImportError, AttributeError, definitions.DefinitionNotFoundError) as exc:
            self._writer.refuse(topic, type_name, f'{reason} (not counted: no Python message '
                                f'module, {exc})', counted=False)
            self._refused[(topic, type_name)] = None
            self.get_logger().warning(f'not recording {type_name} on {topic}: {reason}; its '
                                      'messages cannot be counted (no Python message module)')
            return
        self._writer.refuse(topic, type_name, reason)      # before its first message is counted
        self._refused_sequences[(topic, type_name)] = SequenceWatch()
        self._refused_writers[(topic, type_name)] = len(publishers)
        try:
            if self._counters is None:
                self._counters = Counters(self.context.get_domain_id(), self.get_namespace())
            self._refused[(topic, type_name)] = self._counters.subscribe(
                message_type, topic,
                self._guard(functools.partial(self._on_refused_ready, topic, type_name)),
                subscription_qos(publishers, self._depth))
        except Exception as exc:  # noqa: BLE001 - whatever rclpy raises, the refusal is said
            self._writer.refuse(topic, type_name, f'{reason} (not counted: {exc})', counted=False)
            self._refused[(topic, type_name)] = None
            self.get_logger().warning(f'not recording {type_name} on {topic}: {reason}; its '
                                      f'messages cannot be counted ({exc})')
            return
        self.get_logger().warning(
            f'not recording {type_name} on {topic}: {reason}; its messages are counted in the '
            f"bag's custom_data ({NOT_RECORDED_KEY})")

    def _give_up(self, topic: str, reason: str, type_name: str = '') -> None:
        self._given_up.add(topic)
        self._writer.refuse(topic, type_name, reason, counted=False)
        self.get_logger().error(f'not recording {topic}: {reason}')

    def _subscribe(self, topic: str, type_name: str, publishers: list[TopicEndpointInfo]) -> None:
        try:
            message_type = message_class(type_name)
            found = definitions.message_definition(type_name)
        except (ImportError, AttributeError) as exc:
            self._give_up(topic, f'no Python message module for {type_name} ({exc})', type_name)
            return
        except definitions.DefinitionNotFoundError as exc:
            self._give_up(topic, str(exc), type_name)
            return
        offered = sorted({str(p.topic_type_hash) for p in publishers} - {'INVALID'})
        type_hash = found.type_hash or (offered[0] if len(offered) == 1 else '')
        if offered and found.type_hash and offered != [found.type_hash]:
            self.get_logger().warning(
                f'{topic}: publishers offer {type_name} with type hash(es) '
                f'{", ".join(offered)}, the installed definition has {found.type_hash}'
            )
        try:
            self._writer.add_topic(
                topic,
                found.type_name,
                [offered_qos(p) for p in publishers],
                type_hash,
                (found.encoding, found.text),
            )
        except BagError as exc:
            self._give_up(topic, str(exc), type_name)
            return
        self._recorded_types[topic] = type_name
        self._sequences[topic] = SequenceWatch()
        self._writers[topic] = len(publishers)
        qos = subscription_qos(publishers, self._depth)
        self._subscriptions_by_topic[topic] = self.create_subscription(
            message_type, topic, self._guard(functools.partial(self._on_ready, topic)), qos,
            raw=True)
        self.get_logger().info(f'recording {topic} ({type_name}, {qos.reliability.name.lower()}, '
                               f'{qos.durability.name.lower()})')

    def _poll(self) -> None:
        try:
            self._writer.poll()
        except BagError as exc:
            self.get_logger().error(str(exc), throttle_duration_sec=1.0)

    # -- messages ---------------------------------------------------------------------------------
    def _on_ready(self, topic: str, data: bytes, info: dict) -> None:
        self._on_message(topic, data, info)
        subscription = self._subscriptions_by_topic[topic]
        for _ in range(TAKE_BATCH):
            with subscription.handle:
                taken = subscription.handle.take_message(subscription.msg_type, True)
            if taken is None:
                return
            self._on_message(topic, *taken)

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        lost = self._sequences[topic].take(info.get('publication_sequence_number'),
                                           self._writers.get(topic, 1))
        if lost:
            self._count_lost(topic, lost)
        received_at = self._took(info)
        if self._use_sim_time:
            log_time = self.get_clock().now().nanoseconds
        else:
            log_time = received_at
        publish_time = info.get('source_timestamp') or log_time
        try:
            self._writer.write(topic, data, log_time, publish_time)
        except BagError as exc:
            self.get_logger().error(
                f'message on {topic} dropped: {exc}', throttle_duration_sec=1.0
            )

    def _count_lost(self, topic: str, lost: int) -> None:
        self.lost_at = time.monotonic()
        self._writer.count_lost(
            topic, lost, f'lost before the recorder took them (gaps in the publishers\' sequence '
            f'numbers; queue_depth {self._depth})')
        total = self._sequences[topic].lost
        # Throttled per topic: rclpy's throttle is per call site, so a loss on one topic hid
        # every other topic's for 5 s, and a recorder killed then (no summary) never named them.
        now = time.monotonic()
        if now - self._lost_logged.get(topic, -LOST_LOG_PERIOD) < LOST_LOG_PERIOD:
            return
        self._lost_logged[topic] = now
        self.get_logger().warning(
            f'{topic}: {lost} message(s) lost before the recorder took them ({total} in all; '
            f'queue_depth {self._depth}); the bag\'s custom_data {NOT_RECORDED_KEY} counts them')

    def _on_refused_ready(self, topic: str, type_name: str, data: bytes, info: dict) -> None:
        # As _on_ready: one message per executor turn let a burst of the refused type overflow
        # the counting queue (10,000 refused, 1,554 counted, not a word of the rest).
        self._on_refused(topic, type_name, data, info)
        subscription = self._refused.get((topic, type_name))
        if subscription is None:
            return          # its first message came before subscribe() returned: next turn
        for _ in range(TAKE_BATCH):
            with subscription.handle:
                taken = subscription.handle.take_message(subscription.msg_type, True)
            if taken is None:
                return
            self._on_refused(topic, type_name, *taken)

    def _on_refused(self, topic: str, type_name: str, _data: bytes, info: dict) -> None:
        # What the counting queue dropped all the same shows as sequence gaps: refused as surely
        # as the messages taken, so counted with them (the refusal's warning names them all).
        key = (topic, type_name)
        lost = self._refused_sequences[key].take(info.get('publication_sequence_number'),
                                                 self._refused_writers.get(key, 1))
        if lost:
            self.lost_at = time.monotonic()
        # taken like a recorded message, so that the drain at a stop waits for these too
        self._took(info)
        with self._count_lock:
            self._writer.count_refused(topic, type_name, 1 + lost)

    def _took(self, info: dict) -> int:
        """Count a message taken into the stop's backlog; return when it was received (ns)."""
        with self._count_lock:
            # by the publisher's clock: a message resent after the stop was published before it
            if self.stopping_at is not None and (
                    info.get('source_timestamp') or 0) <= self.stopping_at:
                self.backlog += 1
        return info.get('received_timestamp') or time.time_ns()

    def close(self) -> Path:
        """Finish the bag (idempotent); returns its directory."""
        for timer in (self._discovery_timer, self._poll_timer):
            timer.cancel()
        if self._counters is not None:
            self._counters.close()      # its counts are final before the bag states them
            self._counters = None
        first = not self._writer.closed
        try:
            directory = self._writer.close()
        except BagError:
            if first:       # the caller logs the error; what is missing is said all the same
                self._warn_not_recorded()
            raise
        if first:
            # message_count is what the file holds (what metadata.yaml states), nothing more
            counts = ', '.join(
                f'{name} {info.message_count}' for name, info in self._writer.topics.items()
            )
            self.get_logger().info(
                f'bag written: {directory.resolve()} ({self._writer.message_count} '
                f'message(s){": " + counts if counts else ""})'
            )
            self._warn_not_recorded()
        return directory

    def _warn_not_recorded(self) -> None:
        refused = self._writer.not_recorded
        if refused:
            self.get_logger().warning(f'{not_recorded_summary(refused)} (the bag\'s '
                                      f'custom_data {NOT_RECORDED_KEY} lists them)')


def drain(executor: SingleThreadedExecutor, node: RunRecorderNode, quiet: float = DRAIN_QUIET,
          limit: float = DRAIN_LIMIT, repair: float = DRAIN_REPAIR) -> None:
    """Serve the subscriptions until none delivers a message published before now for ``quiet`` s.

    It serves at most ``limit`` s in all. Quiet counts only waits that found nothing of the
    backlog: a process the machine did not run for a while (a loaded host) has not seen its queues
    empty in that time, and a topic that goes on publishing does not keep the stop waiting. After
    a loss within ``repair`` s of the stop, quiet is ``repair`` s: the middleware was dropping,
    and what it dropped of a publisher's last messages comes again only at the publisher's
    heartbeat. Before the recorder takes one of those, nothing shows that the ones before it were
    lost (seen in the fuzz: 7 of a topic's last messages neither recorded nor counted).
    """
    node.stopping_at = time.time_ns()
    start = time.monotonic()
    backlog, heard, idle = node.backlog, start, 0
    while rclpy.ok() and time.monotonic() < start + limit:
        window = repair if node.lost_at > start - repair else quiet
        if idle >= 5 and time.monotonic() - heard >= window:
            break
        executor.spin_once(timeout_sec=0.05)
        if node.backlog != backlog:
            heard, idle = time.monotonic(), 0
        else:
            idle += 1
        backlog = node.backlog


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stop.append(signum)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        try:
            node = RunRecorderNode()
        except (BagError, ParameterException, ParameterError) as exc:
            print(f'run_recorder_node: {exc}', file=sys.stderr)
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            while not stop and rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
            drain(executor, node)
        except ExternalShutdownException:
            pass
        finally:
            try:
                node.close()
            except BagError as exc:
                node.get_logger().error(f'the bag could not be finished: {exc}')
            executor.shutdown()
            node.destroy_node()
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
