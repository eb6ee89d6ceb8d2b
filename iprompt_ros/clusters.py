"""Seeded random scenes: strawberry clusters for evaluation, and long rows for scaling tests.

Every function takes a seed (or a numpy Generator) and returns a :class:`~iprompt_ros.scene.Scene`, so a
random scene is as reproducible as a bundled file. Fruits never overlap (centres at least two fruit radii
apart) and every stem rises to the table top.
"""

from __future__ import annotations

import math

import numpy as np

from iprompt_ros.scene import Scene

FRUIT_RADIUS = 0.015


def _rng(seed: int | np.random.Generator) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def _stem_root(position: np.ndarray, inclination: float, azimuth: float, table_top_z: float) -> np.ndarray:
    """Root on the table top of a stem leaving ``position`` at ``inclination`` from vertical."""
    rise = table_top_z - position[2]
    lean = rise * math.tan(inclination)
    return np.array([position[0] + lean * math.cos(azimuth), position[1] + lean * math.sin(azimuth),
                     table_top_z])


def random_cluster(seed: int | np.random.Generator, n_neighbours: int | None = None,
                   centre: tuple[float, float] = (0.0, 0.28), table_top_z: float = 0.4,
                   max_inclination: float = 0.25, cluster_radius: float = 0.05, name: str = '') -> Scene:
    """One ripe target (id ``target``) with 1 to 4 unripe neighbours (``n1``, ...) around it.

    Neighbours lie within ``cluster_radius`` of the target, mostly below it (where the gripper comes
    from), on stems inclined up to ``max_inclination`` rad in a random direction; stiffness varies from
    soft to stiff.
    """
    rng = _rng(seed)
    count = int(rng.integers(1, 5)) if n_neighbours is None else int(n_neighbours)
    target = np.array([centre[0] + rng.uniform(-0.04, 0.04), centre[1] + rng.uniform(-0.02, 0.02),
                       rng.uniform(table_top_z - 0.13, table_top_z - 0.07)])
    positions = [target]
    roots = [_stem_root(target, rng.uniform(0.0, 0.05), rng.uniform(0, 2 * math.pi), table_top_z)]
    stiffness = [float(rng.uniform(0.2, 1.0))]
    attempts = 0
    while len(positions) < count + 1:
        attempts += 1
        if attempts > 10000:
            raise RuntimeError(f'random_cluster: no room for {count} neighbours (seed {seed})')
        offset = np.array([rng.uniform(-0.035, 0.035), rng.uniform(-0.025, 0.025), rng.uniform(-0.045, 0.02)])
        candidate = target + offset
        if np.linalg.norm(offset) > cluster_radius or candidate[2] > table_top_z - 0.04:
            continue
        if min(np.linalg.norm(candidate - p) for p in positions) < 2 * FRUIT_RADIUS + 0.002:
            continue
        positions.append(candidate)
        roots.append(_stem_root(candidate, rng.uniform(0.0, max_inclination), rng.uniform(0, 2 * math.pi),
                                table_top_z))
        stiffness.append(float(rng.uniform(0.2, 1.0)))
    ids = ('target',) + tuple(f'n{i}' for i in range(1, count + 1))
    return Scene(ids=ids, ripe=np.array([True] + [False] * count), positions=np.array(positions),
                 stem_roots=np.array(roots), stiffness=np.array(stiffness), table_top_z=table_top_z,
                 name=name or f'random_{seed if isinstance(seed, int) else "rng"}',
                 description=f'random cluster: a ripe target and {count} unripe neighbours')


def with_row(scene: Scene, n_total: int, seed: int | np.random.Generator, start_x: float = 0.5,
             spacing: float = 0.04, table_top_z: float | None = None) -> Scene:
    """``scene`` plus unripe fruits along the row from ``start_x`` on, up to ``n_total`` fruits in all.

    The added fruits hang in a band of the table row away from the scene's own cluster (x >= start_x), so
    they change how much the planner must search but not what it decides: a scaling test.
    """
    rng = _rng(seed)
    table_top_z = scene.table_top_z if table_top_z is None else table_top_z
    extra = max(0, n_total - len(scene))
    index = np.arange(extra)
    # Three lanes across the row, a fruit per lane every ``spacing``: no two fruits overlap.
    x = start_x + spacing * (index // 3)
    y = 0.25 + 0.035 * (index % 3 - 1)
    z = table_top_z - rng.uniform(0.06, 0.15, extra)
    positions = np.stack([x, y, z], axis=1)
    roots = positions.copy()
    roots[:, 2] = table_top_z
    return Scene(ids=scene.ids + tuple(f'row{i}' for i in range(extra)),
                 ripe=np.concatenate([scene.ripe, np.zeros(extra, dtype=bool)]),
                 positions=np.concatenate([scene.positions, positions]),
                 stem_roots=np.concatenate([scene.stem_roots, roots]),
                 stiffness=np.concatenate([scene.stiffness, np.full(extra, np.nan)]),
                 table_top_z=scene.table_top_z, frame_id=scene.frame_id, name=f'{scene.name}+row{extra}',
                 description=scene.description)
