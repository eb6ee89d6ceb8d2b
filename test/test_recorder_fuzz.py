"""A seeded fuzz of run_recorder_node's failure modes: nothing lost without a log line and a count.

Each case starts the recorder as a process, publishes a scenario drawn from its seed over three
topics (a type change on one of them, a burst of ten times the default ``queue_depth`` on one,
maybe a disk that fills up, :mod:`helpers.full_disk_recorder`), ends it with SIGINT or SIGKILL in
the middle of the burst or after it, and reads the bag with three readers: the package's own
(:func:`iprompt_ros.bag.iter_raw_messages`), the ``mcap`` library's (``make_reader``; on a file
cut short it reads record by record up to the cut, as its API allows) and rosbags' AnyReader
(which needs a whole file: after ``iprompt-bag recover`` when the bag needed one).

What "counted" means
--------------------
SIGINT (a clean stop, the disk full or not)
    The bag's final metadata.yaml, custom_data ``not_recorded``: per (topic, type) the messages
    lost before the recorder took them (sequence gaps), not written (the file refused them) and
    refused (a type the topic was not recorded as). For every topic, exactly:
    ``published == read + counted``, the same for every reader, and every count > 0 has its line
    in the node's log. A disk still full at the stop leaves the file cut short: ``iprompt-bag
    info`` must say TRUNCATED, and the counts are checked after ``iprompt-bag recover`` (which
    keeps custom_data).
SIGKILL (no last word)
    The node cannot state what it took last: at most the chunk being filled and what its queues
    held are lost with it, after the last message the file holds (the "tail"). Counted is then
    what the node said before it died: custom_data of the last metadata.yaml it wrote
    (``metadata_period`` 0.1 s) and the totals of its log lines. For every recorded topic, every
    message missing before the last one read (a gap the recorder lived past) must be counted,
    with its line in the log; nothing may be counted that was not missing; ``iprompt-bag info``
    must say the bag needs recovering, and the check runs after ``iprompt-bag recover``. The
    refused type's count may lag the kill by ``metadata_period``: its log line is required, and a
    count no larger than what was published.

``IPROMPT_FUZZ_CASES`` (default 4, the four endings) and ``IPROMPT_FUZZ_SEED`` make a longer soak:
``IPROMPT_FUZZ_CASES=40 pytest test/test_recorder_fuzz.py -s``.
"""

from __future__ import annotations

import json
import os
import random
import re
import signal
import struct
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

pytest.importorskip('rclpy')

import rclpy  # noqa: E402
from mcap.exceptions import McapError  # noqa: E402
from mcap.reader import NonSeekingReader, make_reader  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from std_msgs.msg import Int32, String  # noqa: E402

from iprompt_ros.bag import bag_info, iter_raw_messages, read_metadata  # noqa: E402
from iprompt_ros.graph import spin_for, spin_until  # noqa: E402

from helpers.optional import require  # noqa: E402

require('rosbags')
from rosbags.highlevel import AnyReader  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
HELPER = Path(__file__).resolve().parent / 'helpers' / 'full_disk_recorder.py'
SEED = int(os.environ.get('IPROMPT_FUZZ_SEED', '1722'))
CASES = int(os.environ.get('IPROMPT_FUZZ_CASES', '4'))
STRING, INT32 = 'std_msgs/msg/String', 'std_msgs/msg/Int32'
A, B, C = '/fz/a', '/fz/b', '/fz/c'         # C: String, then Int32 (refused)
TOPICS = (A, B, C)
REFUSED = (C, INT32)
# ten times the queue_depth users run with: the burst
QUEUE_DEPTH = yaml.safe_load((ROOT / 'config' / 'run_recorder.yaml').read_text())[
    '/**']['ros__parameters']['queue_depth']
BURST = 10 * QUEUE_DEPTH
#: The four endings, one per case first; later cases draw theirs.
ENDINGS = [(signal.SIGINT, True, True), (signal.SIGKILL, True, False),
           (signal.SIGINT, False, False), (signal.SIGKILL, False, True)]   # signal, mid, full


@dataclass
class Scenario:
    """What one case publishes and how the recorder ends, drawn from its seed."""

    seed: int
    stop: int                       # SIGINT or SIGKILL
    mid_burst: bool                 # the signal in the middle of the burst, else after it
    burst_on: tuple[str, str]       # (topic, type) the burst is published on
    burst_at: int                   # mid_burst: messages of the burst published before it
    publisher_depth: int            # 10: a KEEP_LAST writer that drops unacknowledged ones too
    disk_room: int | None           # bytes the bag file gets before the disk is full
    max_backlog: int | None
    chunk_size: int
    warm: int                       # messages on A, B and C (as String) before the change
    refused: int                    # Int32 messages on C before the burst
    pads: list[int] = field(default_factory=list)

    @classmethod
    def draw(cls, case: int) -> Scenario:
        rng = random.Random(SEED * 1000 + case)
        stop, mid, full = ENDINGS[case] if case < len(ENDINGS) else (
            rng.choice([signal.SIGINT, signal.SIGKILL]), rng.random() < 0.5, rng.random() < 0.5)
        return cls(seed=SEED * 1000 + case, stop=stop, mid_burst=mid,
                   # the refused type's burst goes to the counting subscription's queue
                   burst_on=(A, STRING) if case % 2 == 0 else REFUSED,
                   burst_at=rng.randint(BURST // 10, BURST * 9 // 10),
                   publisher_depth=rng.choice([10, BURST]),
                   disk_room=rng.randint(20_000, 400_000) if full else None,
                   max_backlog=rng.randint(30_000, 300_000) if full else None,
                   chunk_size=rng.choice([4096, 65536, 786432]),
                   warm=rng.randint(10, 60), refused=rng.randint(3, 30),
                   pads=[rng.randint(0, 200) for _ in range(64)])

    def describe(self) -> str:
        return (f'seed {self.seed}: {signal.Signals(self.stop).name} '
                f'{"mid-burst at " + str(self.burst_at) if self.mid_burst else "after the burst"}'
                f', burst of {BURST} on {self.burst_on[0]} {self.burst_on[1]} (writer depth '
                f'{self.publisher_depth}), chunk_size {self.chunk_size}, disk '
                + (f'full after {self.disk_room} B (backlog {self.max_backlog} B)'
                   if self.disk_room else 'with room'))


class Client:
    """The test's publishers, and what each published, by (topic, type), in order."""

    def __init__(self, context, scenario: Scenario) -> None:
        self.scenario = scenario
        self.node = rclpy.create_node('recorder_fuzz_publisher', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        deep = QoSProfile(depth=scenario.publisher_depth, reliability=ReliabilityPolicy.RELIABLE)
        self.publishers = {(t, STRING): self.node.create_publisher(
            String, t, deep if (t, STRING) == scenario.burst_on else 10) for t in TOPICS}
        self.sent: dict[tuple[str, str], list[int]] = {}

    def publish(self, key: tuple[str, str]) -> None:
        numbers = self.sent.setdefault(key, [])
        number = len(numbers)
        if key[1] == INT32:
            message = Int32(data=number)
        else:       # sizes vary, so that chunks and the disk's room end at no fixed message
            pad = self.scenario.pads[number % len(self.scenario.pads)]
            message = String(data=f'{number} ' + 'x' * pad)
        self.publishers[key].publish(message)
        numbers.append(number)

    def change_type(self) -> bool:
        """C's String writer goes, an Int32 one comes; whether the recorder's counter matches."""
        self.node.destroy_publisher(self.publishers.pop((C, STRING)))
        depth = self.scenario.publisher_depth if self.scenario.burst_on == REFUSED else 10
        self.publishers[REFUSED] = self.node.create_publisher(
            Int32, C, QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE))
        return self.wait(lambda: self.publishers[REFUSED].get_subscription_count() > 0)

    def all_acked(self) -> bool:
        return all(p.wait_for_all_acked(Duration(seconds=30)) for p in self.publishers.values())

    def spin(self, seconds: float) -> None:
        spin_for(self.executor, seconds)

    def wait(self, condition, timeout: float = 30.0) -> bool:
        return spin_until(self.executor, condition, timeout, period=0.05)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def start_recorder(spawn, output: Path, scenario: Scenario):
    parameters = {'output': output, 'bag_name': 'bag', 'topics': f'[{", ".join(TOPICS)}]',
                  'discovery_period': 0.1, 'metadata_period': 0.1, 'flush_period': 0.2,
                  'chunk_size': scenario.chunk_size}      # queue_depth: the default, on purpose
    arguments = [item for name, value in parameters.items() for item in ('-p', f'{name}:={value}')]
    if scenario.disk_room is None:
        return spawn([sys.executable, '-m', 'iprompt_ros.nodes.run_recorder_node', '--ros-args',
                      *arguments])
    return spawn([sys.executable, str(HELPER), '--ros-args', *arguments],
                 {'IPROMPT_DISK_ROOM': str(scenario.disk_room),
                  'IPROMPT_MAX_BACKLOG': str(scenario.max_backlog)})


def play(client: Client, process, scenario: Scenario) -> None:
    """Publish the scenario and send the signal (the publishing stops with it)."""
    assert client.wait(lambda: all(p.get_subscription_count() > 0
                                   for p in client.publishers.values())), 'not subscribed'
    client.spin(0.5)                        # matched both ways: none of the first is dropped
    rng = random.Random(scenario.seed)
    for _ in range(scenario.warm):
        client.publish((rng.choice(TOPICS), STRING))
        client.spin(0.002)
    assert client.change_type(), "the recorder's counter did not subscribe to the new type"
    client.spin(0.5)
    for _ in range(scenario.refused):
        client.publish(REFUSED if rng.random() < 0.7 else (B, STRING))
        client.spin(0.002)
    for i in range(BURST):
        if scenario.mid_burst and i == scenario.burst_at:
            break
        client.publish(scenario.burst_on)
        if i % 100 == 0:                    # the other topics go on through the burst
            client.publish((B, STRING))
    else:
        assert client.all_acked(), 'the recorder did not take the burst in 30 s'
        client.spin(rng.uniform(0.0, 1.0))
    os.killpg(process.pid, scenario.stop)


def numbers_of(data: bytes) -> int:
    return int(deserialize_message(data, String).data.split()[0])


def read_own(bag: Path) -> dict[str, list[int]]:
    found: dict[str, list[int]] = {}
    for raw in iter_raw_messages(bag):
        found.setdefault(raw.topic, []).append(numbers_of(raw.data))
    return found


def read_mcap(file: Path) -> dict[str, list[int]]:
    """Read with the mcap library; a file cut short record by record up to the cut.

    Its seeking reader needs the footer of a whole file and reads nothing of one without it.
    """
    found: dict[str, list[int]] = {}
    with open(file, 'rb') as stream:
        try:
            messages = list(make_reader(stream).iter_messages(log_time_order=False))
        except McapError:
            stream.seek(0)
            messages = []
            try:
                for item in NonSeekingReader(stream).iter_messages(log_time_order=False):
                    messages.append(item)
            except (McapError, EOFError, struct.error):
                pass        # the cut (inside a record: struct.error): what came before it counts
    for _schema, channel, message in messages:
        found.setdefault(channel.topic, []).append(numbers_of(message.data))
    return found


def read_rosbags(bag: Path) -> dict[str, list[int]]:
    found: dict[str, list[int]] = {}
    with AnyReader([bag]) as reader:        # checks the type hashes against the definitions too
        for connection, _time, raw in reader.messages():
            text = reader.deserialize(raw, connection.msgtype).data
            found.setdefault(connection.topic, []).append(int(text.split()[0]))
    return found


def counted(bag: Path) -> dict[tuple[str, str], int | None]:
    """custom_data not_recorded of the bag's metadata.yaml, summed per (topic, type)."""
    entries = json.loads((read_metadata(bag)['custom_data'] or {}).get('not_recorded', '[]'))
    total: dict[tuple[str, str], int | None] = {}
    for entry in entries:
        key = (entry['topic'], entry['type'])
        if entry['messages'] is None or total.get(key, 0) is None:
            total[key] = None
        else:
            total[key] = total.get(key, 0) + entry['messages']
    return total


def logged_lost(log: str) -> dict[str, int]:
    """Return the last total of messages lost per topic that the node logged."""
    totals: dict[str, int] = {}
    for topic, total in re.findall(r'(/\S+): \d+ message\(s\) lost before the recorder took '
                                   r'them \((\d+) in all', log):
        totals[topic] = max(totals.get(topic, 0), int(total))
    return totals


def spans(numbers: list[int]) -> str:
    """'3-7, 9': the runs of a sorted list, for a failure's message."""
    runs: list[list[int]] = []
    for n in numbers:
        if runs and n == runs[-1][1] + 1:
            runs[-1][1] = n
        else:
            runs.append([n, n])
    return ', '.join(str(a) if a == b else f'{a}-{b}' for a, b in runs)


def bag_command(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'iprompt_ros.cli.bag', *argv], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)


FIGURES: list[dict[str, int]] = []


# Case 0 (SIGINT mid-burst, disk full, publisher depth 10) left up to 28 messages of a topic's
# tail neither recorded nor counted in about 1 run in 4: the middleware had dropped them, they
# came again only at the publisher's heartbeat (3 s), and the drain had stopped after 0.3 s quiet,
# before any later message showed the gap. The drain now waits DRAIN_REPAIR after losses.
@pytest.mark.parametrize('case', range(CASES))
def test_nothing_is_lost_without_a_log_line_and_a_count(spawn, ros_context, tmp_path, case):
    scenario = Scenario.draw(case)
    print(scenario.describe())
    client = Client(ros_context, scenario)
    process = start_recorder(spawn, tmp_path, scenario)
    bag = tmp_path / 'bag'
    try:
        play(client, process, scenario)
        # the publishers live on, as a run's nodes do: what they still hold for the recorder
        # (unacknowledged, resent) reaches it while it drains
        client.wait(lambda: process.poll() is not None, 90.0)
    finally:
        client.close()
    code = process.wait(timeout=10)
    log = (tmp_path / 'process0.log').read_text()
    assert 'Traceback' not in log, log
    killed = scenario.stop == signal.SIGKILL
    assert code == (-signal.SIGKILL if killed else 0), log

    # what the recorder left, before any recover
    whole = bag_info(bag).complete
    before = {'own': read_own(bag), 'mcap': read_mcap(bag / 'bag_0.mcap')}
    stated = read_metadata(bag)['message_count']
    if killed or not whole:
        assert not whole, 'a killed recorder left a complete bag?'
        info = bag_command('info', str(bag))
        assert info.returncode == 1 and 'TRUNCATED' in info.stdout, info.stdout + info.stderr
        if not killed:
            assert 'the bag could not be finished' in log and 'iprompt-bag recover' in log, log
        recovered = bag_command('recover', str(bag))
        assert recovered.returncode == 0 and 'recovered' in recovered.stdout, recovered.stderr
    assert bag_info(bag).complete
    info = bag_command('info', str(bag))
    assert info.returncode == 0 and 'complete' in info.stdout, info.stdout + info.stderr

    seen = {'own': read_own(bag), 'mcap': read_mcap(bag / 'bag_0.mcap'),
            'rosbags': read_rosbags(bag)}
    # the three readers agree, and a recover kept exactly what could be read before it
    assert seen['own'] == seen['mcap'] == seen['rosbags'] == before['own'] == before['mcap'], {
        name: {topic: len(numbers) for topic, numbers in found.items()}
        for name, found in [*seen.items(), *((f'{k} before', v) for k, v in before.items())]}
    read = seen['own']
    assert sum(map(len, read.values())) >= stated, 'metadata.yaml stated more than the file held'
    counts = counted(bag)
    logged = logged_lost(log)
    figures = {'published': 0, 'recorded': 0, 'counted': 0, 'tail': 0}
    for key, sent in client.sent.items():
        topic, type_name = key
        count = counts.get(key, 0)
        assert count is not None, f'{key}: not counted'
        figures['published'] += len(sent)
        if key == REFUSED:
            assert topic not in read or len(read[topic]) == len(client.sent.get((C, STRING), []))
            assert f'not recording {INT32} on {C}' in log, log
            assert count <= len(sent)
            if not killed:
                assert count == len(sent), f'{key}: {len(sent)} refused, {count} counted'
            figures['counted'] += count
            figures['tail'] += len(sent) - count
            continue
        got = read.get(topic, [])
        assert got == sorted(set(got)) and set(got) <= set(sent), f'{key}: out of order, twice'
        missing = sorted(set(sent) - set(got))
        figures['recorded'] += len(got)
        if killed:
            # counted: the last metadata.yaml's count, or the last total logged
            count = max(count, logged.get(topic, 0))
            inside = [n for n in missing if got and n < got[-1]]
            assert len(inside) <= count <= len(missing), (
                f'{key}: {len(inside)} missing before its last recorded message, {count} '
                f'counted, {len(missing)} missing in all')
            figures['tail'] += len(missing) - count
        else:
            assert len(sent) == len(got) + count, (
                f'{key}: {len(sent)} published, {len(got)} recorded, {count} counted; missing '
                f'{spans(missing)}')
        figures['counted'] += count
        if count and killed:
            # no summary at the end: the lines the node logged as it went are all there is
            assert topic in logged or 'No space left on device' in log, \
                f'{key}: {count} counted, not logged'
        elif count:
            assert re.search(rf'{re.escape(topic)} {type_name}: \d+ message\(s\)', log), log
    FIGURES.append(figures)
    print(f'{scenario.describe()}: {figures}; counted in custom_data {counts}, logged {logged}; '
          f'in all {len(FIGURES)} case(s): '
          + ', '.join(f'{k} {sum(f[k] for f in FIGURES)}' for k in figures))
