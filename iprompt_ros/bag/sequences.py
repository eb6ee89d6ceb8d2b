"""Messages lost before a recorder took them, told by the publishers' sequence numbers; no ROS.

A DDS writer numbers its samples 1, 2, 3, ... (rmw_fastrtps hands the number to a subscriber as
``publication_sequence_number``). A KEEP_LAST subscription whose history is full drops its oldest
sample without a word: rmw_fastrtps (Jazzy) raises no ``message_lost`` event for it, nor for the
samples a KEEP_LAST writer drops unacknowledged (6,000 sent to a depth of 1,000: 4,986 lost, no
event). The numbers still show the gap.

rclpy gives no writer id with a message, so the numbers of a topic's writers are told apart by
continuity: a message continues the writer whose next number it is. One that continues none is
the first of a writer not seen yet while fewer writers were seen than the graph shows; else a
gap after the writer with the nearest number below it (or a writer that started again, when every
one is above it). Exact with one writer, and with several as long as losses are rarer than
messages; what was lost before a writer's first message taken is not seen.
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: rmw's RMW_MESSAGE_INFO_SEQUENCE_NUMBER_UNSUPPORTED (UINT64_MAX), and anything not below it.
UNSUPPORTED = 2**64 - 1


@dataclass
class SequenceWatch:
    """The writers of one topic by their next sequence number; counts the numbers skipped."""

    expected: list[int] = field(default_factory=list)    # next number per writer, oldest first
    lost: int = 0

    def take(self, sequence: int | None, writers: int = 1) -> int:
        """Note one message; return how many were lost just before it (0: none, or unknown).

        ``writers`` is how many publishers the graph shows on the topic.
        """
        if not isinstance(sequence, int) or not 0 < sequence < UNSUPPORTED:
            return 0
        writers = max(writers, 1)
        if sequence in self.expected:
            self._move(self.expected.index(sequence), sequence)
            return 0
        below = [(e, i) for i, e in enumerate(self.expected) if e < sequence]
        if len(self.expected) < writers or not below:
            self.expected.append(sequence + 1)          # a new writer, or one started again
            del self.expected[:max(len(self.expected) - writers, 0)]
            return 0
        nearest, index = max(below)
        self._move(index, sequence)
        self.lost += sequence - nearest
        return sequence - nearest

    def _move(self, index: int, sequence: int) -> None:
        del self.expected[index]
        self.expected.append(sequence + 1)
