"""A second detector that disagrees with the first: the R10 scenario's relay.

``python -m iprompt_ros.testing.second_detector --offset 0.06 0 0`` takes every frame on
``fruits/ripe`` and ``fruits/unripe`` and sends it again on the same topics, ``--delay`` s later
by its stamp and every pose moved by ``--offset`` (m): two detectors whose calibrations disagree,
their frames interleaved as two cameras' would be. Its own frames it knows by their stamps.
"""

from __future__ import annotations

import argparse
import sys

from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from iprompt_ros.ros.node_main import run_node


class SecondDetector(Node):
    """Sends each frame again, moved by an offset, stamped a little later."""

    def __init__(self, offset: list[float], delay: float) -> None:
        super().__init__('second_detector')
        self.offset, self.delay_ns = offset, int(delay * 1e9)
        self.sent: set[tuple[str, int]] = set()
        self.frames = 0
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = {}
        for topic in ('fruits/ripe', 'fruits/unripe'):
            self.pubs[topic] = self.create_publisher(PoseArray, topic, qos)
            self.create_subscription(PoseArray, topic, lambda m, t=topic: self._on(t, m), qos)

    def _on(self, topic: str, message: PoseArray) -> None:
        stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
        if (topic, stamp) in self.sent:
            self.sent.discard((topic, stamp))
            return
        later = stamp + self.delay_ns
        self.sent.add((topic, later))
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(later, 10**9)
        for pose in message.poses:
            pose.position.x += self.offset[0]
            pose.position.y += self.offset[1]
            pose.position.z += self.offset[2]
        self.pubs[topic].publish(message)
        self.frames += topic == 'fruits/ripe'


def main(args: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--offset', type=float, nargs=3, default=[0.06, 0.0, 0.0])
    parser.add_argument('--delay', type=float, default=0.05)
    known, rest = parser.parse_known_args(sys.argv[1:] if args is None else args)
    return run_node('second_detector', lambda: SecondDetector(known.offset, known.delay), (),
                    rest)


if __name__ == '__main__':
    sys.exit(main())
