"""Picks per second of the in-process evaluation: Ray with 1 and 2 workers, and the local pool.

Every engine evaluates the same held-out clusters (I-ProMP and no pushing) in the same run, in the
order local 2, Ray 1, Ray 2, local 1, then the same again reversed, so that a drift of the
machine's load shows as a difference between the two rounds rather than between engines. Two
rates per run:

- *end to end*: picks / wall seconds from the call to the last result, start-up included (Ray's
  start, the workers' first pybullet);
- *steady*: after each worker's first result, the rate at which results come back, which is what a
  long run (10,000 clusters) sees.

The ratios are of steady rates, averaged over the rounds. The bench also checks that every engine
gave the same results (wall-clock columns apart).

    .venv/bin/python bench/evaluation_scaling.py            # 100 clusters, 200 picks per run
    .venv/bin/python bench/evaluation_scaling.py --quick    # 20 clusters
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from iprompt_ros.config.params import PlannerParams  # noqa: E402
from iprompt_ros.evaluation.engines import PickJob, Setting, run_jobs  # noqa: E402
from iprompt_ros.evaluation.results import WALL_CLOCK_FIELDS, row_from_evaluation  # noqa: E402
from iprompt_ros.planning.clusters import cluster_set  # noqa: E402

RUNS = (('local', 2), ('ray', 1), ('ray', 2), ('local', 1))


def _jobs(count: int) -> list[PickJob]:
    import zlib

    jobs = []
    for layout in cluster_set('held_out', count, 0):
        for mode in ('iprompt', 'no_push'):
            seed = zlib.crc32(f'{layout.name}/target'.encode())
            jobs.append(PickJob(len(jobs), 0, layout, 'target', mode, seed))
    return jobs


def _measure(engine: str, workers: int, jobs: list[PickJob]) -> dict:
    from iprompt_ros.evaluation.picks import PickSpec

    arrivals: list[float] = []
    results: dict[int, tuple] = {}

    def on_result(job: PickJob, result) -> None:
        arrivals.append(time.perf_counter())
        row = row_from_evaluation(PickSpec(job.scene.name, job.scene.name, job.scene, job.target),
                                  result)
        results[job.index] = {k: v for k, v in row.csv_row().items() if k not in WALL_CLOCK_FIELDS}

    began = time.perf_counter()
    stats = run_jobs(engine, jobs, [Setting(PlannerParams.default())], workers, on_result)
    wall = time.perf_counter() - began
    warm = workers           # each worker's first pick builds its pybullet world and planner
    steady = (len(arrivals) - warm) / (arrivals[-1] - arrivals[warm - 1])
    return dict(engine=engine, workers=workers, wall=wall, end_to_end=len(jobs) / wall,
                steady=steady, retries=stats.retries,
                results=[results[k] for k in range(len(jobs))])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--clusters', type=int, default=100)
    parser.add_argument('--quick', action='store_true', help='20 clusters')
    args = parser.parse_args()
    count = 20 if args.quick else args.clusters
    jobs = _jobs(count)
    print(f'{len(jobs)} picks per run ({count} held-out clusters x iprompt, no_push); '
          f'{os.cpu_count()} CPUs')
    print('| round | engine | workers | wall (s) | picks/s end to end | picks/s steady |')
    print('|---|---|---|---|---|---|')
    measured = []
    for round_, order in enumerate((RUNS, RUNS[::-1]), 1):
        for engine, workers in order:
            m = _measure(engine, workers, jobs)
            measured.append(m)
            print(f'| {round_} | {engine} | {workers} | {m["wall"]:.1f} | {m["end_to_end"]:.2f} | '
                  f'{m["steady"]:.2f} |', flush=True)
    reference = measured[0]['results']
    differing = [f'{m["engine"]} {m["workers"]}' for m in measured if m['results'] != reference]

    def steady(engine: str, workers: int) -> float:
        rates = [m['steady'] for m in measured if (m['engine'], m['workers']) == (engine, workers)]
        return sum(rates) / len(rates)

    print()
    print(f'Ray 2 workers / Ray 1 worker (steady): {steady("ray", 2) / steady("ray", 1):.2f}x')
    ray_local = steady('ray', 2) / steady('local', 2)
    print(f'Ray 2 workers / local pool of 2 (steady): {ray_local:.2f}x')
    print(f'local 2 / local 1 (steady): {steady("local", 2) / steady("local", 1):.2f}x')
    print(f'retries: {sum(m["retries"] for m in measured)}; results identical across engines: '
          + ('yes' if not differing else f'NO ({", ".join(differing)})'))
    return 1 if differing else 0


if __name__ == '__main__':
    sys.exit(main())
