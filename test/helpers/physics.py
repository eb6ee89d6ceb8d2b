"""A bare pybullet client, for the tests of what builds bodies in one (sim/tunnel, arm_bodies)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import pybullet as p

from iprompt_ros.sim.params import SimParams

SIM = SimParams.default()
#: Where the ground lies, below the arm base (the world's origin).
GROUND_Z = -SIM.robot.arm_base_height


@contextmanager
def direct_client() -> Iterator[int]:
    """Yield a headless pybullet client of its own, disconnected afterwards."""
    client = p.connect(p.DIRECT)
    try:
        yield client
    finally:
        p.disconnect(client)
