"""The synchronous simulation's clock, without ROS: whose turn it is, and a participant's inbox.

With ``real_time_factor`` 0 the simulation runs as fast as it can. Left alone it would let
simulated time pass while a planner plans or waits for the CPU, and its figures would move with
the machine's load. So the nodes that answer it take *turns* (docs/architecture.md, "The clock"):
after every batch of physics steps, every participant that is *due* has a turn, one after another,
while the clock stands still; the simulation steps on once nobody is due and every goal a
participant sent has arrived. A participant is due when

* a message came on one of its *inputs* since its last turn (a detection frame, a pick report, a
  detection frame another participant passed on), not counting its own;
* the controller took or ended one of its goals since its last turn;
* another participant called one of its services since (the call may have sent a goal);
* it has just joined.

Turns at one moment go by role (planners, then relays, then clients) and then by name, so the
order is a function of who takes part and of what happened, never of the machine. A turn names
how many messages have been sent so far on each topic the participant reads, so that it takes all
of them, whatever order the middleware delivered them in, before it acts. What a participant takes
at a turn it takes in one order too: by rank (goal answers, then states, then inputs), then by
stamp, then as it came (:class:`Inbox`). A participant that keeps only the latest message of a
topic (a detection frame, joint_states, over a keep-last queue that the middleware may thin out)
waits for the newest one the turn names instead of the count, and keeps only that one.

:class:`Schedule` is the simulation's side, :class:`Inbox` a participant's; ``iprompt_ros.ros.
lockstep`` wires them to ROS.
"""

from __future__ import annotations

import bisect
import itertools
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping

#: Roles, in turn order (iprompt_msgs/SyncParticipant).
PLANNER, RELAY, CLIENT = 0, 1, 2
#: Most turns at one moment before the schedule gives up on it (a participant that calls another
#: at every turn, and is called back at every turn, would otherwise hold the clock for ever).
MAX_TURNS_PER_MOMENT = 1000
#: Goals taken (or taken before their sender named them) that the schedule remembers.
REMEMBERED_GOALS = 256


@dataclass(frozen=True)
class Member:
    """A participant as the schedule sees it.

    Attributes
    ----------
    name : str
        Fully qualified node name.
    role : int
        :data:`PLANNER`, :data:`RELAY` or :data:`CLIENT`: the turn order at one moment.
    inputs : frozenset of str
        Topics whose new messages make it due.
    states : frozenset of str
        Topics it reads at its turns without being due for them (joint_states at 50 Hz).
    """

    name: str
    role: int
    inputs: frozenset[str] = frozenset()
    states: frozenset[str] = frozenset()
    instance: int = 0

    @property
    def order(self) -> tuple[int, str]:
        return self.role, self.name


@dataclass(frozen=True)
class Turn:
    """One turn: whose, when, and what the participant must have taken before it acts.

    ``counts`` maps each of its inputs and states to the messages sent on it so far (by the
    simulation and every participant) and the stamp of the newest (s); ``accepted`` and ``ended``
    are its goals (UUID bytes) the controller took and ended since its last turn.
    """

    sequence: int
    name: str
    stamp: float
    counts: dict[str, tuple[int, float]]
    accepted: tuple[bytes, ...] = ()
    ended: tuple[bytes, ...] = ()


@dataclass
class _State:
    member: Member
    seen: dict[str, int] = field(default_factory=dict)      # others' counts at its last turn
    sent: dict[str, int] = field(default_factory=dict)      # its own cumulative counts
    newest: dict[str, float] = field(default_factory=dict)  # ... and newest stamps
    accepted: list[bytes] = field(default_factory=list)
    ended: list[bytes] = field(default_factory=list)
    called: bool = False
    joined: bool = True                                     # no turn yet


class Schedule:
    """Whose turn it is on the simulation's clock.

    The simulation tells it what it published on counted topics (:meth:`published`), which goals
    its controller took and ended (:meth:`goal_accepted`, :meth:`goal_ended`), who joins and
    leaves; it asks for the next turn (:meth:`next_turn`) until there is none and no goal is
    awaited (:meth:`awaited_goals`), and hands each answer back (:meth:`answered`).
    """

    def __init__(self) -> None:
        self._members: dict[str, _State] = {}
        self._published: dict[str, int] = {}      # the simulation's own counts
        self._newest: dict[str, float] = {}       # ... and newest stamps
        self._owners: dict[bytes, str] = {}       # goal -> the participant that sent it
        self._unowned_accepted: list[bytes] = []  # taken before its sender said it sent it
        self._unowned_ended: list[bytes] = []
        self._awaited: dict[bytes, str] = {}      # sent, not arrived yet
        self._arrived: dict[bytes, None] = {}     # taken, newest last (an ordered set)
        self.sequence = 0
        self.turns_this_moment = 0

    # -- membership -----------------------------------------------------------------------------
    @property
    def members(self) -> list[Member]:
        """Participants, in turn order."""
        return sorted((s.member for s in self._members.values()), key=lambda m: m.order)

    def join(self, member: Member) -> None:
        """Take ``member`` in (again: with its new inputs, due for a first turn).

        Another instance of a member (the node started again) replaces it: what the old one sent
        stays counted.
        """
        state = self._members.get(member.name)
        if state is not None and state.member.instance != member.instance:
            self.leave(member.name)
            state = None
        if state is None:
            self._members[member.name] = _State(member)
        else:
            state.member, state.joined = member, True

    def leave(self, name: str) -> bool:
        """Take ``name`` out; whether it was in. Its goals are no longer awaited.

        What it sent stays counted: the others have received it.
        """
        state = self._members.pop(name, None)
        if state is None:
            return False
        for topic, count in state.sent.items():
            self.published(topic, state.newest.get(topic, -float('inf')), count)
        for uuid in [u for u, owner in self._awaited.items() if owner == name]:
            del self._awaited[uuid]
        return True

    # -- what the simulation did ----------------------------------------------------------------
    def published(self, topic: str, stamp: float, count: int = 1) -> None:
        """Count ``count`` more messages the simulation published on ``topic``.

        The newest was stamped ``stamp``.
        """
        self._published[topic] = self._published.get(topic, 0) + count
        self._newest[topic] = max(self._newest.get(topic, stamp), stamp)

    def goal_accepted(self, uuid: bytes) -> None:
        """Take note that the controller took the goal ``uuid`` (judged it, whatever it said)."""
        self._arrived[uuid] = None
        self._awaited.pop(uuid, None)
        self._to_owner(uuid, 'accepted')

    def goal_ended(self, uuid: bytes) -> None:
        """Take note that the goal ``uuid`` ended: its result is on its way to its sender."""
        self._to_owner(uuid, 'ended')

    def _to_owner(self, uuid: bytes, kind: str) -> None:
        owner = self._members.get(self._owners.get(uuid, ''))
        if owner is not None:
            getattr(owner, kind).append(uuid)
            if kind == 'ended':
                del self._owners[uuid]
        elif uuid not in self._owners:
            # its sender has not said yet that it sent it (or it is nobody's we know)
            (self._unowned_accepted if kind == 'accepted' else self._unowned_ended).append(uuid)

    # -- turns ----------------------------------------------------------------------------------
    def count(self, topic: str) -> int:
        """Messages sent on ``topic`` so far, by the simulation and every participant."""
        return self._published.get(topic, 0) + sum(
            s.sent.get(topic, 0) for s in self._members.values())

    def newest(self, topic: str) -> float:
        """Return the stamp of the newest message sent on ``topic`` (s; -inf: none)."""
        stamps = [self._newest.get(topic, -float('inf'))]
        stamps += [s.newest[topic] for s in self._members.values() if topic in s.newest]
        return max(stamps)

    def _others(self, state: _State, topic: str) -> int:
        return self.count(topic) - state.sent.get(topic, 0)

    def _is_due(self, state: _State) -> bool:
        return (state.joined or state.called or bool(state.accepted) or bool(state.ended)
                or any(self._others(state, t) > state.seen.get(t, 0)
                       for t in state.member.inputs))

    def due(self) -> list[str]:
        """Return the participants due for a turn, in turn order."""
        return [m.name for m in self.members if self._is_due(self._members[m.name])]

    def next_turn(self, stamp: float) -> Turn | None:
        """Return the next turn at the simulation's time ``stamp``, or None: nobody is due."""
        turns = self.next_turns(stamp, 1)
        return turns[0] if turns else None

    def next_turns(self, stamp: float, most: int | None = None) -> list[Turn]:
        """Return the next turns at ``stamp``: every participant due of the first role due.

        Planners act at a moment on what came to each of them before it only (their own
        detections, their own goals' answers; their goals drive their own arms), so the turns of
        the planners due can run at once: the same as one after another, in less wall time.
        Relays and clients call others: theirs run one at a time. ``most`` bounds the turns.
        """
        due = self.due()
        if not due or self.turns_this_moment >= MAX_TURNS_PER_MOMENT:
            return []
        role = self._members[due[0]].member.role
        names = [n for n in due if self._members[n].member.role == role] if role == PLANNER \
            else due[:1]
        return [self._turn_of(name, stamp) for name in names[:most]]

    def _turn_of(self, name: str, stamp: float) -> Turn:
        state = self._members[name]
        member = state.member
        topics = sorted(member.inputs | member.states)
        self.sequence += 1
        self.turns_this_moment += 1
        turn = Turn(self.sequence, member.name, stamp,
                    {t: (self.count(t), self.newest(t)) for t in topics},
                    tuple(state.accepted), tuple(state.ended))
        state.seen = {t: self._others(state, t) for t in member.inputs}
        state.accepted, state.ended = [], []
        state.called = state.joined = False
        return turn

    def answered(self, name: str, sent: Mapping[str, tuple[int, float]],
                 goals: Iterable[bytes] = (), called: Iterable[str] = ()) -> None:
        """``name`` answered its turn.

        ``sent``: per counted topic it published on, its cumulative count and newest stamp;
        ``goals`` it sent since its last answer (each awaited until the controller takes it);
        ``called``: participants whose services it called since (each is due).
        """
        state = self._members.get(name)
        if state is None:
            return
        for topic, (count, newest) in sent.items():
            state.sent[topic] = max(state.sent.get(topic, 0), int(count))
            state.newest[topic] = max(state.newest.get(topic, newest), float(newest))
        for uuid in goals:
            self._owners[uuid] = name
            if uuid in self._unowned_accepted:
                self._unowned_accepted.remove(uuid)
                state.accepted.append(uuid)
            elif uuid not in self._arrived:
                self._awaited[uuid] = name
            if uuid in self._unowned_ended:
                self._unowned_ended.remove(uuid)
                state.ended.append(uuid)
        for callee in called:
            if callee in self._members and callee != name:
                self._members[callee].called = True

    def awaited_goals(self) -> dict[bytes, str]:
        """Goals participants said they sent that the controller has not taken yet: by sender."""
        return dict(self._awaited)

    def give_up_goal(self, uuid: bytes) -> None:
        """Stop waiting for ``uuid`` (it never came)."""
        self._awaited.pop(uuid, None)

    def moment_over(self) -> None:
        """Begin a new moment: the simulation steps on."""
        self.turns_this_moment = 0
        # Arrivals and goals nobody has claimed yet are kept across moments (the newest
        # REMEMBERED_GOALS): a goal sent outside its sender's turn (from a service callback of a
        # call by a client that takes no turns) is taken, the clock steps on, and only the
        # sender's next turn names it. Forgotten at the moment's end, it was awaited as if it had
        # never come, and the clock stood still for sync.timeout at every such pick (the soak
        # of bench/hardening.py: 5 s of 5.5 s per pick).
        del self._unowned_accepted[:-REMEMBERED_GOALS]
        del self._unowned_ended[:-REMEMBERED_GOALS]
        for uuid in list(self._arrived)[:-REMEMBERED_GOALS]:
            del self._arrived[uuid]


# -- a participant's side -------------------------------------------------------------------------
@dataclass(order=True)
class _Item:
    key: tuple                                              # (rank, stamp, arrival)
    call: Callable[[], Any] = field(compare=False)
    topic: str | None = field(default=None, compare=False)
    number: int = field(default=0, compare=False)           # the how-many-th on its topic


class Inbox:
    """What a participant received, held for its next turn and taken in one order.

    ``put(rank, stamp, call)`` holds a callback; :meth:`take` runs the held callbacks by rank,
    then stamp, then arrival: those of the messages a turn names, none of those sent after it
    (they wait for the next turn, whatever the middleware's timing). What came, per topic (how
    many, the newest stamp) and per goal answer, tells a turn when everything it names has arrived
    (:meth:`has`). A topic of which only the latest message counts (:meth:`keep_latest`) is waited
    for by its newest stamp, and only its newest message the turn names is taken.
    """

    def __init__(self) -> None:
        self._items: list[_Item] = []
        self._arrivals = itertools.count()
        self.received: dict[str, int] = {}
        self.newest: dict[str, float] = {}
        self.latest: set[str] = set()
        self.answers: set[tuple[str, bytes]] = set()     # ('response' | 'result', goal uuid)

    def __len__(self) -> int:
        return len(self._items)

    def keep_latest(self, topic: str) -> None:
        """Of ``topic`` only the latest message counts."""
        self.latest.add(topic)

    def put(self, rank: int, stamp: float, call: Callable[[], Any],
            topic: str | None = None) -> None:
        """Hold ``call``, of the message just counted on ``topic`` (None: a goal's answer)."""
        number = self.received.get(topic, 0) if topic is not None else 0
        bisect.insort(self._items, _Item((rank, stamp, next(self._arrivals)), call, topic,
                                         number))

    def forget_counts(self) -> None:
        """Count from naught again (a simulation started again counts from naught)."""
        self.received.clear()
        self.newest.clear()

    def count(self, topic: str, stamp: float = -float('inf')) -> None:
        self.received[topic] = self.received.get(topic, 0) + 1
        self.newest[topic] = max(self.newest.get(topic, stamp), stamp)

    def _lacks(self, topic: str, count: int, newest: float) -> bool:
        if topic in self.latest:
            return count > 0 and self.newest.get(topic, -float('inf')) < newest - 1e-9
        return self.received.get(topic, 0) < count

    def has(self, counts: Mapping[str, tuple[int, float]],
            answers: Iterable[tuple[str, bytes]] = ()) -> bool:
        """Whether every message of ``counts`` and every goal answer of ``answers`` has come.

        ``counts`` per topic: the cumulative count and the newest stamp.
        """
        return (not any(self._lacks(t, n, newest) for t, (n, newest) in counts.items())
                and all(a in self.answers for a in answers))

    def missing(self, counts: Mapping[str, tuple[int, float]],
                answers: Iterable[tuple[str, bytes]] = ()) -> list[str]:
        """Return what of ``counts`` and ``answers`` has not come, in words."""
        words = [(f'the message of {newest:.3f} s on {t}' if t in self.latest
                  else f'{n - self.received.get(t, 0)} on {t}')
                 for t, (n, newest) in sorted(counts.items()) if self._lacks(t, n, newest)]
        words += [f'the {kind} of goal {uuid.hex()[:8]}' for kind, uuid in answers
                  if (kind, uuid) not in self.answers]
        return words

    def adopt(self, counts: Mapping[str, tuple[int, float]],
              answers: Iterable[tuple[str, bytes]] = ()) -> None:
        """Count what never came as come (it was sent before this participant could hear it)."""
        for topic, (n, newest) in counts.items():
            self.received[topic] = max(self.received.get(topic, 0), n)
            self.newest[topic] = max(self.newest.get(topic, newest), newest)
        self.answers.update(answers)

    def take(self, counts: Mapping[str, tuple[int, float]] | None = None) -> int:
        """Run the held callbacks of what ``counts`` names, in order; how many ran.

        ``counts``: a turn's topics, each with the messages sent so far and the newest's stamp;
        messages beyond them stay held. Of a latest-only topic only the newest message within them
        runs, older ones are dropped. None: every held callback.
        """
        counts = counts or {}
        taken, kept = [], []
        newest: dict[str, _Item] = {}
        for item in self._items:
            topic = item.topic
            if topic in self.latest:
                bound = counts[topic][1] + 1e-9 if topic in counts else float('inf')
                if item.key[1] <= bound:
                    if topic not in newest or item.key[1:] >= newest[topic].key[1:]:
                        newest[topic] = item
                else:
                    kept.append(item)
            elif topic is None or topic not in counts:
                taken.append(item)
            elif item.number <= counts[topic][0]:
                taken.append(item)
            else:
                kept.append(item)
        taken = sorted(taken + list(newest.values()))
        self._items = kept
        for item in taken:
            item.call()
        return len(taken)
