"""Running an evaluation: every pick in every mode, over ROS or in process.

Over ROS, one :class:`~iprompt_ros.evaluation.lane.Lane` runs per mode, ``jobs`` at a time on
domains of their own; in process, no ROS graph is needed.
"""

from __future__ import annotations

import queue
import sys
import threading
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from iprompt_ros.evaluation.engines import RETRIES, Setting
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
    #: In process: picks run now, picks read back from the journal (--resume), picks sent again
    #: after their worker was lost, and picks given up after ``--retries`` losses.
    ran: int = 0
    resumed: int = 0
    worker_retries: int = 0
    lost: int = 0

    def merged(self, other: 'Run') -> 'Run':
        """Return this run followed by ``other`` (another perception's picks, say)."""
        return Run(self.rows + other.rows, self.warnings + other.warnings,
                   self.retries + other.retries, self.error or other.error,
                   self.interrupted or other.interrupted, self.ran + other.ran,
                   self.resumed + other.resumed, self.worker_retries + other.worker_retries,
                   self.lost + other.lost)


@dataclass(frozen=True)
class Planned:
    """One way an in-process run plans its picks, and how its rows are labelled.

    ``perception`` is ``--perception``'s label of ``setting.perception``; ``swept`` the values of
    the swept parameters (``--sweep``) in ``setting.params``, as (name, value) pairs.
    """

    setting: Setting
    perception: str = 'truth'
    swept: tuple = ()


def run_in_process(
    specs: Sequence[PickSpec], modes: Sequence[str], plans: Sequence[Planned], jobs: int,
    progress: bool = True, engine: str = 'local', address: str | None = None,
    retries: int = RETRIES, directory: Path | None = None,
) -> Run:
    """Every pick in every mode and way of planning, without ROS (``--in-process``).

    The picks run on ``engine`` (:mod:`iprompt_ros.evaluation.engines`) with ``jobs`` workers.
    With a ``directory``, every finished pick goes to its journal at once
    (:mod:`iprompt_ros.evaluation.journal`) and the picks the journal already holds are not run
    again: they are read back, so that a resumed run gives the same rows as one never stopped.
    Rows come in the run's order: per way of planning, per pick, per mode.
    """
    from tqdm import tqdm

    from iprompt_ros.evaluation.engines import PickJob, run_jobs
    from iprompt_ros.evaluation.journal import Journal, pick_key, read_journal

    work, keys, labels = [], [], []
    for number, plan in enumerate(plans):
        for spec in specs:
            seed = zlib.crc32(f'{spec.layout.name}/{spec.target}'.encode())
            for mode in modes:
                work.append(PickJob(len(work), number, spec.layout, spec.target, mode, seed))
                keys.append(pick_key(plan.perception, plan.swept, spec.scene, spec.target, mode))
                labels.append(spec)
    done = read_journal(directory) if directory is not None else {}
    rows: list[PickRow | None] = [done.get(key) for key in keys]
    todo = [job for job in work if rows[job.index] is None]
    outcome = Run(resumed=len(work) - len(todo))
    journal = Journal(directory) if directory is not None else None
    bar = tqdm(total=len(work), initial=outcome.resumed, unit='pick',
               desc=f'evaluating ({engine})', file=sys.stderr, disable=not progress,
               dynamic_ncols=True, mininterval=0.5, smoothing=0.05)

    def on_result(job, result) -> None:
        plan = plans[job.setting]
        row = row_from_evaluation(labels[job.index], result)
        row.perception, row.swept = plan.perception, dict(plan.swept)
        if journal is not None:
            journal.write(keys[job.index], row)
        rows[job.index] = row
        outcome.ran += 1
        bar.update(1)

    try:
        stats = run_jobs(engine, todo, [p.setting for p in plans], jobs, on_result, retries,
                         address)
        outcome.worker_retries, outcome.lost = stats.retries, stats.lost
        outcome.warnings += stats.notes
    except KeyboardInterrupt:
        outcome.interrupted = True
    except (RuntimeError, ConnectionError) as exc:     # the engine failed: a pool, a cluster
        outcome.error = f'{engine}: {exc}'
    finally:
        bar.close()
        if journal is not None:
            journal.close()
    outcome.rows = [row for row in rows if row is not None]
    return outcome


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
            # one line, not a traceback; the others stop cleanly
            except Exception as exc:  # noqa: BLE001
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
