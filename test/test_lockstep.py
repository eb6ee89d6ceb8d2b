"""The synchronous clock without ROS: whose turn it is, and a participant's inbox."""

from __future__ import annotations


from iprompt_ros.behaviour.lockstep import CLIENT, PLANNER, RELAY, Inbox, Member, Schedule

from helpers.optional import require

require('hypothesis')
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

FRAMES = '/fruits/ripe'
REPORTS = '/harvester_sim_node/pick_report'
RELAYED = '/left_arm/fruits/ripe'


def _schedule(*members: Member) -> Schedule:
    schedule = Schedule()
    for member in members:
        schedule.join(member)
    return schedule


def _turns(schedule: Schedule, stamp: float = 0.0, answers=None) -> list[str]:
    """Every turn of one moment, answered with ``answers[name]`` (sent, goals, called)."""
    names = []
    while (turn := schedule.next_turn(stamp)) is not None:
        names.append(turn.name)
        sent, goals, called = (answers or {}).get(turn.name, ({}, (), ()))
        schedule.answered(turn.name, sent, goals, called)
    schedule.moment_over()
    return names


PLANNER_A = Member('/planner_node', PLANNER, frozenset({FRAMES}))
CLIENT_A = Member('/harvester_demo', CLIENT, frozenset({REPORTS, FRAMES}))
ALLOCATOR = Member('/allocator_node', RELAY, frozenset({FRAMES, REPORTS}))
LEFT = Member('/left_arm/planner_node', PLANNER, frozenset({RELAYED}),
              frozenset({'/left_arm/joint_states'}))


def test_a_new_participant_has_a_turn_then_only_for_its_inputs():
    schedule = _schedule(CLIENT_A, PLANNER_A)
    assert _turns(schedule) == ['/planner_node', '/harvester_demo']     # joined: by role
    assert _turns(schedule) == []                                       # nothing new
    schedule.published(REPORTS, 1.0)
    assert _turns(schedule, 1.0) == ['/harvester_demo']                 # only its input
    schedule.published(FRAMES, 1.1)
    assert _turns(schedule, 1.1) == ['/planner_node', '/harvester_demo']


def test_a_turn_names_the_counts_and_newest_stamps_of_its_topics():
    schedule = _schedule(LEFT)
    _turns(schedule)
    schedule.published('/left_arm/joint_states', 0.02)
    schedule.published('/left_arm/joint_states', 0.04)
    assert _turns(schedule) == []                       # a state gives no turn of its own
    schedule.published(RELAYED, 0.1)
    turn = schedule.next_turn(0.1)
    assert turn.counts == {RELAYED: (1, 0.1), '/left_arm/joint_states': (2, 0.04)}


@given(st.permutations([PLANNER_A, CLIENT_A, ALLOCATOR, LEFT]))
def test_the_turn_order_is_by_role_then_name_whatever_the_order_they_joined(members):
    schedule = _schedule(*members)
    assert _turns(schedule) == ['/left_arm/planner_node', '/planner_node', '/allocator_node',
                                '/harvester_demo']


def test_what_a_participant_relays_gives_its_readers_a_turn_but_not_itself():
    schedule = _schedule(ALLOCATOR, LEFT)
    _turns(schedule)
    schedule.published(FRAMES, 0.1)
    relayed = {RELAYED: (1, 0.1)}
    assert _turns(schedule, 0.1, {'/allocator_node': (relayed, (), ())}) == [
        '/allocator_node', '/left_arm/planner_node']
    # the relay's counts stay: the planner is not due for the same frame again
    assert _turns(schedule, 0.1) == []
    turn_counts = []
    schedule.published(FRAMES, 0.2)
    while (turn := schedule.next_turn(0.2)) is not None:
        turn_counts.append((turn.name, turn.counts.get(RELAYED)))
        sent = {RELAYED: (2, 0.2)} if turn.name == '/allocator_node' else {}
        schedule.answered(turn.name, sent)
    assert turn_counts == [('/allocator_node', None), ('/left_arm/planner_node', (2, 0.2))]


def test_a_callee_has_a_turn_after_its_caller_and_a_goal_is_awaited_until_it_came():
    schedule = _schedule(PLANNER_A, CLIENT_A)
    _turns(schedule)
    schedule.published(REPORTS, 2.0)
    turn = schedule.next_turn(2.0)
    assert turn.name == '/harvester_demo'
    schedule.answered(turn.name, {}, called=['/planner_node', '/nobody'])
    turn = schedule.next_turn(2.0)
    assert turn.name == '/planner_node'                  # it was called: its goal is reported now
    schedule.answered(turn.name, {}, goals=[b'g1'])
    assert schedule.awaited_goals() == {b'g1': '/planner_node'}
    assert schedule.next_turn(2.0) is None               # nobody due; the goal is awaited though
    schedule.goal_accepted(b'g1')
    assert schedule.awaited_goals() == {}
    turn = schedule.next_turn(2.0)
    assert (turn.name, turn.accepted) == ('/planner_node', (b'g1',))   # its answer, at its turn
    schedule.answered(turn.name, {})
    schedule.goal_ended(b'g1')
    turn = schedule.next_turn(2.0)
    assert (turn.name, turn.ended) == ('/planner_node', (b'g1',))


def test_a_goal_taken_before_its_sender_said_so_goes_to_its_sender():
    schedule = _schedule(PLANNER_A)
    _turns(schedule)
    schedule.goal_accepted(b'g2')                         # sent while another had its turn
    schedule.goal_ended(b'g2')                            # refused at once
    assert _turns(schedule, 0.0, {}) == []                # nobody knows whose it is yet
    schedule.goal_accepted(b'g3')
    schedule.goal_ended(b'g3')
    schedule.answered('/planner_node', {}, goals=[b'g3'])
    turn = schedule.next_turn(0.0)
    assert (turn.accepted, turn.ended) == ((b'g3',), (b'g3',))
    assert schedule.awaited_goals() == {}


def test_leaving_and_starting_again_keep_what_was_sent_counted():
    schedule = _schedule(ALLOCATOR, LEFT)
    _turns(schedule)
    schedule.published(FRAMES, 0.1)
    _turns(schedule, 0.1, {'/allocator_node': ({RELAYED: (5, 0.1)}, (), ())})
    assert schedule.count(RELAYED) == 5
    schedule.join(Member(ALLOCATOR.name, RELAY, ALLOCATOR.inputs, instance=2))  # started again
    assert schedule.count(RELAYED) == 5 and schedule.newest(RELAYED) == 0.1
    assert _turns(schedule, 0.1) == ['/allocator_node']   # the new one's first turn only
    _turns(schedule, 0.2, {'/allocator_node': ({RELAYED: (1, 0.2)}, (), ())})
    schedule.published(FRAMES, 0.2)
    assert _turns(schedule, 0.2, {'/allocator_node': ({RELAYED: (1, 0.2)}, (), ())}) == [
        '/allocator_node', '/left_arm/planner_node']
    assert schedule.count(RELAYED) == 6
    assert schedule.leave('/allocator_node') and schedule.count(RELAYED) == 6
    assert not schedule.leave('/allocator_node')


def test_a_participant_that_leaves_is_no_longer_awaited():
    schedule = _schedule(PLANNER_A, CLIENT_A)
    _turns(schedule)
    schedule.answered('/planner_node', {}, goals=[b'g4'])
    schedule.leave('/planner_node')
    assert schedule.awaited_goals() == {} and [m.name for m in schedule.members] == [
        '/harvester_demo']


def test_a_goal_taken_before_its_sender_named_it_is_not_awaited_moments_later():
    # The soak of bench/hardening.py: planner_node sent its goal from a pick_next call of a client
    # that takes no turns; the controller took it, the clock stepped on, and the planner named it
    # only at its next turn. The schedule had forgotten the arrival and awaited the goal for
    # sync.timeout (5 s) at every pick.
    schedule = _schedule(PLANNER_A)
    _turns(schedule)
    schedule.goal_accepted(b'g1')
    for _ in range(3):
        schedule.moment_over()
    schedule.answered('/planner_node', {}, goals=[b'g1'])
    assert schedule.awaited_goals() == {}
    turn = schedule.next_turn(0.1)      # due: the controller took its goal
    assert (turn.name, turn.accepted) == ('/planner_node', (b'g1',))


def test_a_goal_named_before_it_came_is_awaited_until_it_comes():
    schedule = _schedule(PLANNER_A)
    _turns(schedule)
    schedule.answered('/planner_node', {}, goals=[b'g2'])
    schedule.moment_over()
    assert schedule.awaited_goals() == {b'g2': '/planner_node'}
    schedule.goal_accepted(b'g2')
    assert schedule.awaited_goals() == {}


def test_remembered_goals_are_bounded():
    from iprompt_ros.behaviour.lockstep import REMEMBERED_GOALS
    schedule = _schedule(PLANNER_A)
    for i in range(3 * REMEMBERED_GOALS):
        schedule.goal_accepted(b'n%d' % i)      # nobody's: a client's that takes no turns
        schedule.moment_over()
    schedule.answered('/planner_node', {}, goals=[b'n0'])      # long forgotten: awaited
    assert schedule.awaited_goals() == {b'n0': '/planner_node'}
    schedule.answered('/planner_node', {}, goals=[b'n%d' % (3 * REMEMBERED_GOALS - 1)])
    assert b'n%d' % (3 * REMEMBERED_GOALS - 1) not in schedule.awaited_goals()


def test_turns_at_one_moment_are_bounded():
    # two participants that call each other at every turn cannot hold the clock for ever
    a, b = Member('/a', PLANNER), Member('/b', PLANNER)
    schedule = _schedule(a, b)
    given_turns = 0
    while (turn := schedule.next_turn(0.0)) is not None:
        given_turns += 1
        schedule.answered(turn.name, {}, called=['/b' if turn.name == '/a' else '/a'])
    from iprompt_ros.behaviour.lockstep import MAX_TURNS_PER_MOMENT
    assert given_turns == MAX_TURNS_PER_MOMENT
    schedule.moment_over()
    assert schedule.next_turn(0.1) is not None


# -- the inbox ------------------------------------------------------------------------------------
ITEMS = [(0, 0.0, 'response'), (1, 0.08, 'state 0.08'), (1, 0.1, 'state 0.10'),
         (2, 0.1, 'ripe 0.1'), (2, 0.1, 'unripe 0.1'), (3, 0.1, 'report')]


@given(st.permutations(range(len(ITEMS))))
def test_an_inbox_is_taken_in_one_order_whatever_order_it_came_in(arrival):
    inbox = Inbox()
    taken = []
    # ripe before unripe: those two share rank and stamp, so arrival decides; fix that as the
    # node does (one topic per rank)
    for index in arrival:
        rank, stamp, what = ITEMS[index]
        rank = rank * 10 + (1 if what.startswith('unripe') else 0)
        inbox.put(rank, stamp, lambda what=what: taken.append(what))
    assert inbox.take() == len(ITEMS)
    assert taken == [what for _, _, what in ITEMS]
    assert len(inbox) == 0


def test_a_latest_only_topic_keeps_the_newest_and_is_waited_for_by_its_stamp():
    inbox = Inbox()
    inbox.keep_latest('/joint_states')
    taken = []
    for stamp in (0.02, 0.04, 0.06):
        inbox.count('/joint_states', stamp)
        inbox.put(1, stamp, lambda s=stamp: taken.append(s), '/joint_states')
    # a keep-last queue dropped messages before they reached the node: only the newest counts
    assert inbox.has({'/joint_states': (5, 0.06)})
    assert not inbox.has({'/joint_states': (5, 0.08)})
    assert inbox.missing({'/joint_states': (5, 0.08)}) == ['the message of 0.080 s on '
                                                           '/joint_states']
    inbox.take()
    assert taken == [0.06]


def test_every_message_topic_is_waited_for_by_count_and_goal_answers_by_id():
    inbox = Inbox()
    inbox.count(REPORTS, 1.0)
    assert not inbox.has({REPORTS: (2, 2.0)})
    assert inbox.missing({REPORTS: (2, 2.0)}, [('result', b'\x01' * 16)]) == [
        f'1 on {REPORTS}', 'the result of goal 01010101']
    inbox.count(REPORTS, 2.0)
    inbox.answers.add(('result', b'\x01' * 16))
    assert inbox.has({REPORTS: (2, 2.0)}, [('result', b'\x01' * 16)])
    inbox.adopt({FRAMES: (7, 0.7)}, [('response', b'\x02' * 16)])
    assert inbox.has({FRAMES: (7, 0.7)}, [('response', b'\x02' * 16)])


@given(st.permutations([REPORTS] * 3 + ['/joint_states'] * 3))
def test_a_turn_takes_what_it_names_and_leaves_what_came_after_it(topics):
    # three reports and three joint states, interleaved any way on the wire (each topic in the
    # order sent, as a DDS writer delivers); the turn names the first two reports and the states
    # up to 0.04 s: the rest is the next turn's
    inbox = Inbox()
    inbox.keep_latest('/joint_states')
    stamps = {REPORTS: iter([1.0, 2.0, 3.0]), '/joint_states': iter([0.02, 0.04, 0.06])}
    taken = []
    for topic in topics:
        stamp = next(stamps[topic])
        inbox.count(topic, stamp)
        inbox.put(0 if topic == REPORTS else 1, stamp,
                  lambda t=topic, s=stamp: taken.append((t, s)), topic)
    inbox.take({REPORTS: (2, 2.0), '/joint_states': (2, 0.04)})
    assert taken == [(REPORTS, 1.0), (REPORTS, 2.0), ('/joint_states', 0.04)]
    taken.clear()
    inbox.take({REPORTS: (3, 3.0), '/joint_states': (3, 0.06)})
    assert taken == [(REPORTS, 3.0), ('/joint_states', 0.06)]
    assert len(inbox) == 0
