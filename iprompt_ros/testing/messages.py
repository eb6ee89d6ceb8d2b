"""Message helpers of the hardening scenarios.

They are raw CDR, stamps and a subscription that keeps up with 1 kHz.
"""

from __future__ import annotations

import struct
from typing import Callable

import numpy as np


def deserialize(data: bytes, message_type):
    from rclpy.serialization import deserialize_message
    return deserialize_message(data, message_type)


def header_stamp_ns(cdr: bytes) -> int:
    """Return the header stamp of a serialised message that starts with a std_msgs/Header.

    The message is CDR, little-endian.
    """
    sec, nanosec = struct.unpack_from('<iI', cdr, 4)   # after the 4-byte encapsulation header
    return sec * 1_000_000_000 + nanosec


def stamp_ns(stamp) -> int:
    """Return a builtin_interfaces Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def draining_subscription(node, message_type, topic: str, qos, keep: Callable[[bytes, int], None]):
    """Return a raw subscription whose callback takes every message waiting.

    Each message goes to ``keep(cdr, received_ns)``. One executor pass costs far more than taking a
    message; draining keeps a Python receiver up with hundreds of messages per second.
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


def take_joint_states(
        received: list[bytes]) -> list[tuple[object, np.ndarray, np.ndarray, np.ndarray]]:
    """Return each JointState in ``received`` with its position, velocity and effort arrays.

    Serialised messages, which are taken (the list is emptied).
    """
    from sensor_msgs.msg import JointState

    rows = [deserialize(data, JointState) for data in received]
    received.clear()
    return [(m, np.array(m.position), np.array(m.velocity), np.array(m.effort)) for m in rows]
