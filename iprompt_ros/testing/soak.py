"""Soak: consecutive picks through the ROS system, each on a fresh seeded random cluster.

Each cluster (:func:`iprompt_ros.planning.clusters.random_cluster`) is loaded into
``harvester_sim_node`` through its ``scene`` parameter and picked by ``planner_node``'s
``~/pick_next``: every pick reported, both nodes alive, RSS and open file descriptors flat.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iprompt_ros.graph import Harness
from iprompt_ros.testing.system import System, plannable_clusters

# -- bounds (the tests assert them; the bench prints against them) --------------------------------
#: Soak: resident memory either node may gain from the end of the warm-up picks to the last pick
#: (bytes). The warm-up (SOAK_WARMUP picks) fills the allocator's arenas, Fast DDS's history pools
#: and pybullet's caches; after it, allocator noise is a few MB whatever the run's length (the
#: planner: +1.3 MB over 200 picks). 20 MB over the full run (200 picks) allows 100 kB per pick,
#: less than one scene's pybullet bodies and shapes or one pick's messages leaked each time. The CI
#: run (10 picks) can only catch leaks of MBs per pick; the full bench run is the one that measures
#: the slope.
SOAK_RSS_GROWTH = 20 * 2 ** 20
#: Soak: open file descriptors either node may gain after the warm-up (nothing should open files
#: per pick).
SOAK_FD_GROWTH = 2
SOAK_WARMUP = 3


@dataclass
class SoakResult:
    asked: int
    picks: int                                  # goals sent (pick_next accepted)
    reports: int                                # pick reports received
    outcomes: dict[str, int]
    refused: list[str]                          # pick_next refusals, with the reason
    missing: list[str]                          # picks without a report, or scenes never seen
    samples: dict[str, list[tuple[int, int]]]   # per node: (RSS, fds) after every pick
    alive: bool
    wall_s: float

    def growth(self, name: str) -> tuple[int, int]:
        """(RSS bytes, fds) gained from the end of the warm-up to the last pick."""
        rows = self.samples[name]
        base = rows[min(SOAK_WARMUP, len(rows)) - 1]
        since = SOAK_WARMUP - 1
        return (max(r for r, _ in rows[since:]) - base[0],
                max(f for _, f in rows[since:]) - base[1])

    def violations(self) -> list[str]:
        out = [] if self.alive else ['a node died']
        out += self.refused + self.missing
        if self.picks != self.asked or self.reports != self.picks:
            out.append(f'{self.picks} picks of {self.asked} sent, {self.reports} reported')
        for name, rows in self.samples.items():
            if not rows:
                out.append(f'{name}: no samples')
                continue
            rss, fds = self.growth(name)
            if rss >= SOAK_RSS_GROWTH:
                out.append(
                    f'{name} RSS +{rss / 2 ** 20:.1f} MB ({self.slope(name) / 1024:.0f} kB/pick)'
                )
            if fds > SOAK_FD_GROWTH:
                out.append(f'{name} +{fds} file descriptors')
        return out

    def slope(self, name: str) -> float:
        """Least-squares RSS growth per pick after the warm-up (bytes per pick)."""
        rss = [r for r, _ in self.samples[name][SOAK_WARMUP - 1:]]
        return float(np.polyfit(np.arange(len(rss)), rss, 1)[0]) if len(rss) > 2 else math.nan

    def summary(self) -> str:
        parts = [
            f'{self.picks} picks of {self.asked} clusters in {self.wall_s:.0f} s, {self.reports} '
            'reported '
            f'({", ".join(f"{k} {v}" for k, v in sorted(self.outcomes.items()))}); '
            f'{"both nodes alive" if self.alive else "A NODE DIED"}'
        ]
        for name, rows in self.samples.items():
            if not rows:
                continue
            rss, fds = self.growth(name)
            parts.append(
                f'{name} RSS {rows[0][0] / 2 ** 20:.1f} -> {rows[-1][0] / 2 ** 20:.1f} MB '
                f'(+{rss / 2 ** 20:.1f} '
                f'MB after {SOAK_WARMUP} warm-up picks, {self.slope(name) / 1024:.0f} kB/pick), '
                f'fds {rows[0][1]} -> {rows[-1][1]} (+{fds})'
            )
        if self.refused or self.missing:
            parts.append(f'refused {self.refused[:3]}, missing {self.missing[:3]}')
        return '; '.join(parts)


def write_scene(scene, path: Path) -> Path:
    import yaml
    path.write_text(yaml.safe_dump(scene.to_dict(), sort_keys=False))
    return path


def soak(h: Harness, picks: int = 10, first_seed: int = 0) -> SoakResult:
    """Return ``picks`` consecutive picks, each on a fresh seeded random cluster.

    The picks go through the ROS system.
    """
    began = time.monotonic()
    clusters = plannable_clusters(picks, first_seed)
    folder = h.workdir / 'scenes'
    folder.mkdir(exist_ok=True)
    paths = [write_scene(scene, folder / f'random_{seed}.yaml') for seed, scene in clusters]
    system = System(h, scene=str(paths[0]), real_time_factor=0.0)
    system.wait_ready()
    outcomes: dict[str, int] = {}
    refused, missing = [], []
    samples: dict[str, list[tuple[int, int]]] = {'harvester_sim_node': [], 'planner_node': []}
    sent = 0
    for k, ((seed, scene), path) in enumerate(zip(clusters, paths)):
        if k > 0:
            result = h.set_parameter('harvester_sim_node', 'scene', str(path))
            if result is None or not result.successful:
                missing.append(
                    f'seed {seed}: scene refused ({None if result is None else result.reason})'
                )
                continue
        if not system.wait_for_scene(scene):
            missing.append(f'seed {seed}: the planner never saw the scene')
            continue
        # the planner may not have the last goal's result yet
        answer = system.pick_next(busy_for=5.0)
        if not answer.success:
            refused.append(f'seed {seed}: {answer.message}')
            continue
        sent += 1
        report = system.wait_pick_report(sent, 60.0)
        if report is None:
            missing.append(f'seed {seed}: no pick report')
            break
        outcomes[report.outcome] = outcomes.get(report.outcome, 0) + 1
        if not (system.sim.alive() and system.planner.alive()):
            break
        for name, row in system.resources().items():
            samples[name].append(row)
    h.spin_for(0.5)
    return SoakResult(
        asked=picks,
        picks=sent,
        reports=len(system.pick_reports),
        outcomes=outcomes,
        refused=refused,
        missing=missing,
        samples=samples,
        alive=system.sim.alive() and system.planner.alive(),
        wall_s=time.monotonic() - began,
    )
