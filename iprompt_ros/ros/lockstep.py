"""A node's side of the synchronous simulation's clock: its turns (behaviour/lockstep.py).

A :class:`Participant` joins the clock of a harvester_sim_node that runs synchronously (its
``/sim_sync/participants`` entry), takes its turns (``/sim_sync/turn``) and answers them
(``/sim_sync/done``). While the simulation gives it turns, the messages it counts are held in an
:class:`~iprompt_ros.behaviour.lockstep.Inbox` and taken at its next turn, in one order, once every
message the turn names has come; outside a synchronous simulation (real time, a real robot) they
are taken as they come, and nothing else changes. The node reads the clock of its decisions from
:meth:`Participant.now`: the turn's time, the simulation's clock standing still.

A client (``hold``) answers a turn only while it waits on the simulation: between two such waits
its own code runs and the clock stands still, so that what it asks for next lands at the same
moment of the simulation however long that code takes (it says it still lives, ``working``, every
``KEEPALIVE`` s meanwhile).
"""

from __future__ import annotations

import threading
import time
import uuid as uuid_module
from typing import Any, Callable

from iprompt_msgs.msg import SyncClock, SyncDone, SyncParticipant, SyncTurn
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from unique_identifier_msgs.msg import UUID

from iprompt_ros.behaviour.lockstep import CLIENT, PLANNER, RELAY, Inbox
from iprompt_ros.ros.conversions import time_stamp

__all__ = ['CLIENT', 'PLANNER', 'RELAY', 'Participant', 'TURN_TOPIC', 'DONE_TOPIC',
           'PARTICIPANTS_TOPIC', 'CLOCK_TOPIC', 'TURN_QOS', 'PARTICIPANTS_QOS', 'CLOCK_QOS',
           'header_stamp', 'raw_stamp']

TURN_TOPIC, DONE_TOPIC = '/sim_sync/turn', '/sim_sync/done'
PARTICIPANTS_TOPIC, CLOCK_TOPIC = '/sim_sync/participants', '/sim_sync/clock'
TURN_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
#: The clock's latest state, for a node that starts after it changed.
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Each participant's latest entry, for a simulation that starts after it.
PARTICIPANTS_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Wall seconds a turn waits for the messages it names; then they count as come (they were sent
#: before this node could hear them: DDS had not matched its subscription to a publisher that had
#: just started) and the log says so.
ARRIVAL_TIMEOUT = 5.0
#: Wall seconds a participant's first turn waits for the messages on their way; what it names
#: beyond them was sent before this node could hear it.
FIRST_ARRIVAL = 0.5
#: Wall seconds a participant's first turn waits for DDS to match its counted subscriptions with
#: every publisher of their topics, and its counted publishers with every participant that reads
#: them: a message sent before the two ends matched would be lost to the reader.
MATCH_TIMEOUT = 10.0
#: Wall seconds a turn waits for the answers of the services it called.
REPLY_TIMEOUT = 2.0
#: Without a turn (anyone's: a turn unanswered is sent again every 0.2 s) for this long (wall s)
#: while messages wait, the simulation has gone: they are taken as they come again.
ORPHAN_TIMEOUT = 5.0
#: A holding client says it lives this often (wall s): well within the least sync.timeout.
KEEPALIVE = 0.1
#: How often the participant looks at the waits above (wall s).
WATCH_PERIOD = 0.05


def header_stamp(message: Any) -> float:
    """Return the ``header.stamp`` of a message, in seconds (the order of a turn's messages)."""
    stamp = message.header.stamp
    return stamp.sec + stamp.nanosec * 1e-9


def raw_stamp(data: bytes) -> float:
    """Return the header stamp of a serialised message that starts with a std_msgs/Header."""
    if len(data) < 12:
        return 0.0
    order = 'little' if data[1] & 1 else 'big'
    return (int.from_bytes(data[4:8], order, signed=True)
            + int.from_bytes(data[8:12], order) * 1e-9)


def _uuid_bytes(value: Any) -> bytes:
    return bytes(bytearray(value.uuid)) if hasattr(value, 'uuid') else bytes(value)


class Participant:
    """This node's turns on a synchronous simulation's clock.

    Parameters
    ----------
    node : Node
    role : int
        :data:`PLANNER`, :data:`RELAY` or :data:`CLIENT` (the turn order at one moment).
    hold : bool
        A client: a turn is answered only at :meth:`release`, while its code waits on the
        simulation.
    log : callable, optional
        ``log(severity, text)`` (a :class:`~iprompt_ros.ros.callbacks.ThrottledLog`); default the
        node's logger.

    Attributes
    ----------
    synchronous : bool
        The simulation gives this node turns now.
    on_turn : callable, optional
        Called at each turn after the inbox is taken: what the node does at a moment besides
        reacting to messages (the allocator's allocation).
    """

    def __init__(self, node: Node, role: int, hold: bool = False,
                 log: Callable[[str, str], Any] | None = None) -> None:
        self.node, self.role, self.hold = node, role, hold
        self.name = node.get_fully_qualified_name()
        self._log = log or self._node_log
        self.inbox = Inbox()
        self.synchronous = False
        self.on_turn: Callable[[], None] | None = None
        self._inputs: dict[str, bool] = {}          # topic -> is a state
        self._subscriptions: dict[str, Any] = {}
        self._outputs: dict[str, Any] = {}          # counted publishers, by topic
        self._entries: dict[str, SyncParticipant] = {}      # every participant's entry
        self._matched_once = False
        self._worked = 0.0                          # the last working message (monotonic s)
        self._sent: dict[str, tuple[int, float]] = {}   # topic -> (count, newest stamp)
        self._goals: list[bytes] = []               # sent since the last answer
        self._mine: set[bytes] = set()              # every goal sent (its response is awaited)
        self._expected: set[bytes] = set()          # goals whose result is asked for
        self._called: list[str] = []
        self._later: list[Callable[[], None]] = []     # work to do once the turn is answered
        self._pending: list[tuple[Any, Callable[[Any], None], Any, float]] = []
        self._turn: SyncTurn | None = None          # under way: not answered yet
        self._taken = False                         # its messages are taken
        self._counts: dict[str, tuple[int, float]] = {}     # what the turn under way names
        self._first = False                         # the turn under way is the first of a clock
        self._turn_since = 0.0
        self._last_turn = time.monotonic()
        self._last_sequence = 0
        self._last_done: SyncDone | None = None     # sent again if its turn is sent again
        self._now: float | None = None
        self._waiting: Callable[[], bool] | None = None     # a client's wait, while it waits
        self.held = False                           # a client holds its turn
        self._lock = threading.Lock()               # the keepalive thread publishes too
        self._announced = False
        self._instance = int.from_bytes(uuid_module.uuid4().bytes[:8], 'little')
        self._done_pub = node.create_publisher(SyncDone, DONE_TOPIC, TURN_QOS)
        self._participant_pub = node.create_publisher(SyncParticipant, PARTICIPANTS_TOPIC,
                                                      PARTICIPANTS_QOS)
        self.clock: SyncClock | None = None         # the simulation's last word on its clock
        node.create_subscription(SyncTurn, TURN_TOPIC, self._on_turn, TURN_QOS)
        node.create_subscription(SyncClock, CLOCK_TOPIC, self._on_clock, CLOCK_QOS)
        node.create_subscription(SyncParticipant, PARTICIPANTS_TOPIC, self._on_entry,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        node.create_timer(WATCH_PERIOD, self._watch, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._keepalive: threading.Thread | None = None
        self._closed = threading.Event()
        if hold:
            self._keepalive = threading.Thread(target=self._keep_alive, daemon=True,
                                               name='lockstep-keepalive')
            self._keepalive.start()

    def _node_log(self, severity: str, text: str) -> None:
        # one call site per severity: rclpy refuses a logging line that changes its severity
        logger = self.node.get_logger()
        if severity == 'info':
            logger.info(text)
        elif severity == 'warning':
            logger.warning(text)
        else:
            logger.error(text)

    # -- joining --------------------------------------------------------------------------------
    def announce(self) -> None:
        """Join the clock: publish this node's entry (again, once its inputs changed)."""
        self._announced = True
        inputs = sorted(t for t, state in self._inputs.items() if not state)
        states = sorted(t for t, state in self._inputs.items() if state)
        self._participant_pub.publish(SyncParticipant(node=self.name, instance=self._instance,
                                                      role=self.role, inputs=inputs,
                                                      states=states))

    def leave(self) -> None:
        """Take no more turns (answering the one under way)."""
        self._closed.set()
        try:
            if self._turn is not None:
                self._answer()
            self._participant_pub.publish(SyncParticipant(node=self.name, instance=self._instance,
                                                          role=self.role, leaving=True))
        except Exception:   # noqa: BLE001 - the context shut down under a signal: the clock
            pass            # sees the node leave the graph instead

    # -- what the node receives -----------------------------------------------------------------
    def subscribe(self, message_type: Any, topic: str, callback: Callable[[Any], None],
                  qos: Any, rank: int, state: bool = False,
                  stamp: Callable[[Any], float] | None = None, latest: bool = False,
                  **options: Any) -> Any:
        """Subscribe, counted: the messages are held for the next turn while synchronous.

        ``rank`` orders them at a turn (lower first); ``state``: new messages give no turn of their
        own (joint_states); ``stamp(message)`` orders messages of one rank (default arrival).
        ``latest``: the node keeps only the latest message (a keep-last queue may drop older ones):
        a turn waits for the newest by its stamp, and only that one is held.
        """
        name: list[str] = []

        since = time.time_ns()

        def deliver(message: Any, info: Any) -> None:
            when = stamp(message) if stamp is not None else 0.0
            history = 0 < info.get('source_timestamp', 0) < since
            if not history:
                self.inbox.count(name[0], when)
            if not self.synchronous:
                callback(message)
                return
            # A transient local publisher's history (sent before this subscription was made) is
            # in no turn's count: it is taken at the next turn, before what that turn names.
            self.inbox.put(rank, when, lambda: callback(message), None if history else name[0])
            self._proceed()

        subscription = self.node.create_subscription(message_type, topic, deliver, qos, **options)
        name.append(subscription.topic_name)
        self._subscriptions[subscription.topic_name] = subscription
        if latest:
            self.inbox.keep_latest(subscription.topic_name)
        self._inputs[subscription.topic_name] = state
        if self._announced:
            self.announce()
        return subscription

    def answer(self, kind: str, goal: Any, callback: Callable[[Any], None],
               rank: int = 0) -> Callable[[Any], None]:
        """Wrap the done callback of a goal's ``'response'`` or ``'result'`` future."""
        key = (kind, _uuid_bytes(goal))

        def deliver(future: Any) -> None:
            self.inbox.answers.add(key)
            if not self.synchronous:
                callback(future)
                return
            self.inbox.put(rank, 0.0, lambda: callback(future))
            self._proceed()
        return deliver

    # -- what the node sends --------------------------------------------------------------------
    def output(self, publisher: Any) -> Any:
        """Count ``publisher``'s messages (another participant reads them); ``publisher``."""
        self._outputs[publisher.topic_name] = publisher
        return publisher

    def publish(self, publisher: Any, message: Any) -> None:
        """Publish a message with a header on a counted topic (one another participant reads)."""
        self._outputs.setdefault(publisher.topic_name, publisher)
        publisher.publish(message)
        count, newest = self._sent.get(publisher.topic_name, (0, -float('inf')))
        self._sent[publisher.topic_name] = (count + 1, max(newest, header_stamp(message)))

    def goal_uuid(self) -> UUID:
        """Return a new goal's id: the clock waits for the goal, a turn for its answers."""
        value = uuid_module.uuid4().bytes
        self._goals.append(value)
        self._mine.add(value)
        return UUID(uuid=list(value))

    def expect_result(self, goal: Any) -> None:
        """Take note that this node asked for the result of ``goal``: its end waits for it."""
        self._expected.add(_uuid_bytes(goal))

    def called(self, service: str) -> None:
        """Take note that this node called ``service`` of another participant (a turn for it)."""
        node = service.rsplit('/', 1)[0] or '/'
        if node not in self._called:
            self._called.append(node)

    def call(self, client: Any, request: Any, on_answer: Callable[[Any], None]) -> Any:
        """Call a participant's service; ``on_answer(future)`` runs within this turn, in order.

        While synchronous the turn waits for the answer (at most ``REPLY_TIMEOUT`` s: then
        ``on_answer`` gets the future undone); otherwise ``on_answer`` is the future's done
        callback.
        """
        future = client.call_async(request)
        self.called(client.srv_name)
        if self.synchronous and self._turn is not None:
            self._pending.append((future, on_answer, client, time.monotonic()))
            future.add_done_callback(lambda _: self._proceed())
        else:
            future.add_done_callback(on_answer)
        return future

    # -- the clock ------------------------------------------------------------------------------
    def now(self) -> float | None:
        """Return the time of this node's decisions on a synchronous clock (s), else None."""
        return self._now if self.synchronous else None

    def _on_entry(self, entry: SyncParticipant) -> None:
        self._entries[entry.node] = entry

    def _all_matched(self) -> bool:
        """Whether DDS matched every counted subscription and publisher of this node.

        Each subscription with every publisher of its topic in the graph; each counted publisher
        with every reader of its topic, the participants that read it among them.
        """
        node = self.node
        for topic, subscription in self._subscriptions.items():
            if subscription.get_publisher_count() < node.count_publishers(topic):
                return False
        if self._outputs:
            # who reads what: every participant's entry (they come late to a node just started)
            if self.clock is None:
                return False
            members = set(self.clock.participants) - {self.name}
            if not members <= set(self._entries):
                return False
        for topic, publisher in self._outputs.items():
            readers = {name for name, entry in self._entries.items()
                       if name in members and name != self.name and not entry.leaving
                       and (topic in entry.inputs or topic in entry.states)}
            infos = node.get_subscriptions_info_by_topic(topic)
            present = {f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos}
            if not readers <= present or publisher.get_subscription_count() < len(infos):
                return False
        return True

    def _on_clock(self, clock: SyncClock) -> None:
        self.clock = clock
        if not clock.synchronous:
            self._go_asynchronous('the simulation\'s clock runs free now')

    def takes_turns(self, name: str) -> bool:
        """Whether the simulation's clock gives ``name`` turns now (False: it runs free)."""
        return self.clock is not None and self.clock.synchronous and \
            name in self.clock.participants

    def _on_turn(self, turn: SyncTurn) -> None:
        # anyone's turn says the simulation lives (a turn unanswered is sent again every 0.2 s)
        self._last_turn = time.monotonic()
        if turn.node != self.name:
            return
        if turn.sequence == self._last_sequence:
            # sent again: the first did not come, or the answer did not (DDS had not matched the
            # two ends yet); under way, it is answered when done
            if self._turn is None and self._last_done is not None:
                self._done_pub.publish(self._last_done)
            return
        restarted = turn.sequence < self._last_sequence       # a simulation started again
        first = not self.synchronous or restarted
        self._last_sequence = turn.sequence
        if restarted:
            self.inbox.take()
            self.inbox.forget_counts()    # the new simulation counts from naught
        if first:
            # A new clock (the first turn, or a simulation started again): what came before it is
            # taken now; what it counted before this node could hear it counts as come, once what
            # is still on its way had FIRST_ARRIVAL s to come.
            self.inbox.take()
        self._first = first
        self.synchronous = True
        if self._turn is not None:
            self._answer()          # an older turn the simulation gave up on
        self._turn, self._taken = turn, False
        self._turn_since = time.monotonic()
        self._proceed()

    def _needs(self, turn: SyncTurn) -> tuple[dict[str, tuple[int, float]],
                                              set[tuple[str, bytes]]]:
        counts = {t: (int(n), newest.sec + newest.nanosec * 1e-9)
                  for t, n, newest in zip(turn.topics, turn.counts, turn.newest)}
        answers = {('response', _uuid_bytes(u)) for u in turn.accepted
                   if _uuid_bytes(u) in self._mine}
        answers |= {('result', _uuid_bytes(u)) for u in turn.ended
                    if _uuid_bytes(u) in self._expected}
        return counts, answers

    def _proceed(self) -> None:
        """Carry the turn under way as far as what has come allows."""
        turn = self._turn
        if turn is None:
            return
        if not self._taken:
            if not self._matched_once:
                if not self._all_matched():
                    if time.monotonic() - self._turn_since < MATCH_TIMEOUT:
                        return
                    self._log('warning', f'turn {turn.sequence}: DDS did not match every '
                                         f'counted topic within {MATCH_TIMEOUT:g} s; going on')
                self._matched_once = True
                self._turn_since = time.monotonic()
            counts, answers = self._needs(turn)
            if not self.inbox.has(counts, answers):
                waited = time.monotonic() - self._turn_since
                if waited < (FIRST_ARRIVAL if self._first else ARRIVAL_TIMEOUT):
                    return
                if self._first:
                    self.inbox.adopt(counts, answers)
            if not self.inbox.has(counts, answers):
                self._log('warning', f'turn {turn.sequence}: never came: '
                                     f'{", ".join(self.inbox.missing(counts, answers))} '
                                     f'(matched publishers: {self._matched(counts)}); going on '
                                     'without')
                self.inbox.adopt(counts, answers)
            self._taken = True
            self._counts = counts
            self._now = turn.stamp.sec + turn.stamp.nanosec * 1e-9
            self.inbox.take(counts)
            for kind, uuid in answers:
                self.inbox.answers.discard((kind, uuid))
                if kind == 'result':
                    self._expected.discard(uuid)
                    self._mine.discard(uuid)
            if self.on_turn is not None:
                self.on_turn()
        while self._pending:
            future, on_answer, client, since = self._pending[0]
            if not future.done():
                if time.monotonic() - since < REPLY_TIMEOUT:
                    return
                client.remove_pending_request(future)
            self._pending.pop(0)
            on_answer(future)
        self.inbox.take(self._counts)   # what came meanwhile that the turn names
        if self.hold and (self._waiting is None or self._waiting()):
            self.held = True
            return
        self._answer()

    def _matched(self, counts: dict) -> str:
        """Return the publishers matched / in the graph of the topics of ``counts`` it lacks."""
        words = []
        for topic, subscription in self._subscriptions.items():
            if topic in counts and self.inbox.missing({topic: counts[topic]}):
                words.append(f'{topic} {subscription.get_publisher_count()}/'
                             f'{self.node.count_publishers(topic)}')
        return ', '.join(words) or '-'

    def _answer(self, working: bool = False) -> None:
        with self._lock:
            turn = self._turn
            if turn is None:
                return
            done = SyncDone(sequence=turn.sequence, node=self.name, working=working)
            if not working:
                done.topics = sorted(self._sent)
                done.counts = [self._sent[t][0] for t in done.topics]
                done.newest = [time_stamp(self._sent[t][1]) for t in done.topics]
                done.goals = [UUID(uuid=list(g)) for g in self._goals]
                done.called = list(self._called)
                self._goals, self._called = [], []
                self._turn, self.held = None, False
                self._last_done = done
            self._done_pub.publish(done)
        if not working:
            later, self._later = self._later, []
            for work in later:
                work()

    def after_turn(self, work: Callable[[], None]) -> None:
        """Do ``work`` right after this turn is answered (at once outside a turn).

        What need not hold the clock (a plan only published, the arm waiting for nothing) runs
        while the simulation steps on, and before this node takes anything else: its inputs are
        those of the turn. What it publishes on counted topics is counted at the next turn.
        """
        if self._turn is None or not self.synchronous:
            work()
        else:
            self._later.append(work)

    # -- a client's waits -----------------------------------------------------------------------
    def release(self, condition: Callable[[], bool] | None) -> None:
        """Wait, as a client, on the simulation until ``condition()`` (None: it waits no more).

        A turn it holds is answered now; the next turn at which ``condition()`` holds is held.
        """
        self._waiting = condition
        if condition is not None and self._turn is not None and self._taken:
            if condition():
                self.held = True
            else:
                self._answer()

    def _keep_alive(self) -> None:
        while not self._closed.wait(KEEPALIVE):
            if self._turn is not None:
                try:
                    self._answer(working=True)
                except Exception:   # noqa: BLE001 - the node or its context went away
                    return

    def _watch(self) -> None:
        if self._turn is not None and not self.held:
            self._proceed()
            if self._turn is not None and not self._taken:
                # waiting for DDS (matching, a message on its way): it lives, it works
                now = time.monotonic()
                if now - self._worked > KEEPALIVE:
                    self._worked = now
                    self._answer(working=True)
        elif (self.synchronous and len(self.inbox)
              and time.monotonic() - self._last_turn > ORPHAN_TIMEOUT):
            self._go_asynchronous(f'no turn from the simulation for {ORPHAN_TIMEOUT:g} s')

    def _go_asynchronous(self, why: str) -> None:
        if not self.synchronous:
            return
        self.synchronous, self._turn, self.held, self._now = False, None, False, None
        self._log('info', f'{why}: taking messages as they come')
        self.inbox.take()
        for future, on_answer, _client, _since in self._pending:
            future.add_done_callback(on_answer)
        self._pending = []

    def describe(self) -> str:
        """Return this node's standing on the clock in one line (for a wait that timed out)."""
        if not self.synchronous:
            return 'the clock runs free for this node'
        turn = self._turn
        state = ('no turn under way' if turn is None else
                 f'turn {turn.sequence} {"held" if self.held else "under way"}'
                 f'{"" if self._taken else ", its messages not all come"}')
        return (f'synchronous: {state}; last turn (anyone\'s) '
                f'{time.monotonic() - self._last_turn:.1f} s ago; {len(self.inbox)} message(s) '
                'held for the next turn')

    def close(self) -> None:
        """Leave the clock and stop the keepalive."""
        self.leave()
