"""Running an evaluation: every pick in every mode, over ROS or in process.

Over ROS, one :class:`~iprompt_ros.evaluation.lane.Lane` runs per mode, ``jobs`` at a time on
domains of their own; in process, no ROS graph is needed.
"""

from __future__ import annotations

import queue
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from iprompt_ros.evaluation.lane import Lane, Stopped
from iprompt_ros.evaluation.picks import PickSpec, SetupError
from iprompt_ros.evaluation.results import HARNESS_FAILURES, PickRow, row_from_evaluation


@dataclass
class Run:
    rows: list[PickRow] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    retries: int = 0
    error: str = ''
    interrupted: bool = False

    def merged(self, other: 'Run') -> 'Run':
        """Return this run followed by ``other`` (another perception's picks, say)."""
        return Run(self.rows + other.rows, self.warnings + other.warnings,
                   self.retries + other.retries, self.error or other.error,
                   self.interrupted or other.interrupted)


def run_in_process(
    specs: Sequence[PickSpec], modes: Sequence[str], jobs: int, progress: bool = True,
    perception=None, params=None,
) -> Run:
    """Every pick in every mode without ROS (``--in-process``), ``jobs`` worker processes.

    ``perception`` (:mod:`iprompt_ros.evaluation.perception`; default the truth) is what the
    planner is told; ``params`` the planner's parameters (default config/planner.yaml's).
    """
    from tqdm import tqdm

    from iprompt_ros.evaluation import evaluate_in_process

    with tqdm(
        total=len(specs) * len(modes),
        unit='pick',
        desc='evaluating in process',
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
        mininterval=0.2,
    ) as bar:
        results = evaluate_in_process([(spec.layout, spec.target) for spec in specs], tuple(modes),
                                      jobs=jobs, progress=lambda: bar.update(1),
                                      perception=perception, params=params)
    rows = [row_from_evaluation(spec, result)
            for spec, result in zip((spec for spec in specs for _ in modes), results)]
    return Run(rows=rows)


def run(specs: Sequence[PickSpec], modes: Sequence[str], output: Path, timeout: float, jobs: int,
        base_domain: int, progress: bool = True,
        arguments: dict[str, list[str]] | None = None) -> Run:
    """Every pick in every mode over ROS: a lane per mode, ``jobs`` at once.

    ``arguments`` adds ROS arguments per node name (``harvester_sim_node``, ``planner_node``):
    what the planner is told (:func:`~iprompt_ros.evaluation.perception.ros_arguments`).
    """
    from tqdm import tqdm

    outcome = Run()
    stop = threading.Event()
    lock = threading.Lock()
    bar = tqdm(total=len(specs) * len(modes), unit='pick', desc='evaluating', file=sys.stderr,
               disable=not progress, dynamic_ncols=True, mininterval=0.2)
    clean = {m: 0 for m in modes}

    def on_pick(row: PickRow) -> None:
        with lock:
            clean[row.mode] += row.clean
            bar.set_postfix_str(
                f'{row.mode} {row.scene}; clean ' + ' '.join(f'{m} {clean[m]}' for m in modes),
                refresh=False,
            )
            bar.update(1)
            if row.outcome in HARNESS_FAILURES:
                bar.write(f'{row.scene} / {row.target} / {row.mode}: {row.outcome}: {row.reason}')

    domains: queue.Queue[int] = queue.Queue()
    for k in range(jobs):
        domains.put(base_domain + k)
    results: dict[str, list[PickRow]] = {}
    lanes: dict[str, Lane] = {}

    def work(mode: str) -> None:
        domain = domains.get()
        try:
            if stop.is_set():
                return
            lane = Lane(mode, specs, domain, output, timeout, stop, on_pick, arguments)
            lanes[mode] = lane
            try:
                lane.run()
            except Stopped:
                pass
            except SetupError as exc:
                with lock:
                    outcome.error = outcome.error or str(exc)
                stop.set()
            except Exception as exc:  # noqa: BLE001 - one line, not a traceback; the others stop cleanly
                with lock:
                    outcome.error = outcome.error or f'{mode}: {type(exc).__name__}: {exc}'
                stop.set()
            results[mode] = lane.rows
            with lock:
                outcome.retries += lane.retries
            if lane.recorder_lost:
                with lock:
                    outcome.warnings.append(lane.recorder_lost)
        finally:
            domains.put(domain)

    threads = [
        threading.Thread(target=work, args=(mode,), name=f'lane-{mode}', daemon=True)
        for mode in modes
    ]
    pending = list(threads)
    try:
        # At most ``jobs`` lanes hold a domain at once; the others wait for one in work().
        for thread in threads:
            thread.start()
        while any(t.is_alive() for t in threads):
            for thread in threads:
                thread.join(timeout=0.2)
        pending = []
    except KeyboardInterrupt:
        outcome.interrupted = True
        stop.set()
        for thread in pending:
            while thread.is_alive():
                try:
                    thread.join(timeout=0.5)
                except KeyboardInterrupt:
                    pass
    finally:
        bar.close()
    order = {(s.scene, s.target): k for k, s in enumerate(specs)}
    for mode in modes:
        outcome.rows += results.get(mode, lanes[mode].rows if mode in lanes else [])
    outcome.rows.sort(
        key=lambda r: (order.get((r.scene, r.target), len(order)), modes.index(r.mode))
    )
    return outcome
