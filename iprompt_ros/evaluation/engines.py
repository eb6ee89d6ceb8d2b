"""Where in-process picks run: a local pool of worker processes, or Ray tasks.

Every pick is one :class:`PickJob`. A worker process builds what a pick needs (a
:class:`~iprompt_ros.sim.harvester.Harvester`: one headless pybullet, and a planner per
:class:`Setting`) once, on its first pick, and keeps it for the run's every later pick. Results
come back to the caller as they finish, in any order (``on_result``), so that they can be written
to disk at once (:mod:`iprompt_ros.evaluation.journal`); a pick's result does not depend on which
worker ran it or what that worker ran before (a pick loads its scene and resets the arm).

``local``
    :class:`concurrent.futures.ProcessPoolExecutor` on this machine (``--jobs`` processes).
``ray``
    One Ray task per pick (``@ray.remote(num_cpus=1)``), on a local Ray started with ``--jobs``
    CPUs or on a running cluster (``address``). Ray itself retries a task whose worker died up to
    3 times by default, silently; here its retries are off (``max_retries=0``) and a task lost
    with its worker is submitted again by :func:`run_ray`, at most ``retries`` times, so that
    every retry is counted in :class:`EngineStats`.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import uuid
import zlib
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from iprompt_ros.evaluation.in_process import PickEvaluation, PickNotRun, evaluate_pick
from iprompt_ros.evaluation.perception import Perception
from iprompt_ros.evaluation.picks import MODES
from iprompt_ros.planning.scene import Scene

#: The engines ``--engine`` takes; the first is the default.
ENGINES = ('local', 'ray')
#: Times a pick lost with its worker is tried again, by default (``--retries``).
RETRIES = 2


@dataclass(frozen=True)
class Setting:
    """One way the picks are planned: the planner's parameters and what the planner is told.

    Attributes
    ----------
    params : PlannerParams
    perception : Perception or None
        :mod:`iprompt_ros.evaluation.perception`; None: the truth.
    """

    params: object
    perception: object | None = None


@dataclass(frozen=True)
class PickJob:
    """One pick: ``target`` of ``scene`` in ``mode``, planned the way of setting ``setting``.

    ``seed`` seeds the perception's detector errors (the same in every mode and engine).
    ``index`` is the pick's place in the run's order.
    """

    index: int
    setting: int
    scene: Scene
    target: str
    mode: str
    seed: int


@dataclass
class EngineStats:
    """What an engine did besides the picks.

    ``retries``: picks sent again after a worker was lost; ``lost``: picks given up, lost more
    than ``retries`` times; ``workers``: the CPUs the picks ran on.
    """

    retries: int = 0
    lost: int = 0
    workers: int = 0
    notes: list[str] = field(default_factory=list)


# -- the worker's side ----------------------------------------------------------------------------
class Worker:
    """What one worker process holds: a harvester per simulated arm, a planner per setting."""

    def __init__(self, settings: Sequence[Setting]) -> None:
        self.settings = list(settings)
        self._harvesters: dict[str, object] = {}
        self._planners: dict[int, object] = {}

    def pick(self, job: PickJob):
        """Return the :class:`~iprompt_ros.evaluation.PickEvaluation` of ``job``.

        Or a :class:`~iprompt_ros.evaluation.PickNotRun` with the reason it could not be run.
        """
        try:
            setting = self.settings[job.setting]
            planner = self._planner(job.setting)
            return evaluate_pick(self._harvester(setting.params), planner, job.scene, job.target,
                                 job.mode, perception=setting.perception, seed=job.seed)
        # a pick that cannot be planned or run is a result too
        except Exception as exc:  # noqa: BLE001
            return PickNotRun(job.scene.name, job.target, job.mode, f'{type(exc).__name__}: {exc}')

    def _planner(self, setting: int):
        from iprompt_ros.planning.planner import IProMPPlanner

        if setting not in self._planners:
            self._planners[setting] = IProMPPlanner(self.settings[setting].params)
        return self._planners[setting]

    def _harvester(self, params):
        # The simulated arm and funnel come from the planner's arm and gripper parameters; a sweep
        # over SIP's margins shares one pybullet per worker.
        from iprompt_ros.sim.harvester import Harvester

        key = repr((params.arm, params.gripper))
        if key not in self._harvesters:
            self._harvesters[key] = Harvester(planner=params)
        return self._harvesters[key]


_POOL_WORKER: list[Worker] = []


def _pool_start(settings: Sequence[Setting]) -> None:
    # A forked worker inherits the CLI's SIGTERM handler (raise KeyboardInterrupt); the pool's
    # terminate() then printed a worker's traceback at the end of every run. The parent handles
    # Ctrl-C for all.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _POOL_WORKER[:] = [Worker(settings)]


def _pool_pick(job: PickJob):
    return _POOL_WORKER[0].pick(job)


#: Per Ray worker process: the run (its token) -> the worker built on its first pick.
_RAY_WORKERS: dict[str, Worker] = {}


def evaluate_pick_task(token: str, settings: Sequence[Setting], job: PickJob):
    """Return one pick's result: the Ray task (the worker's title: ``ray::evaluate_pick_task``).

    ``settings`` is the same object reference for every pick of a run; the worker builds from it
    once per run (``token``).
    """
    if token not in _RAY_WORKERS:
        _RAY_WORKERS.clear()            # a worker that served an earlier run frees its pybullet
        _RAY_WORKERS[token] = Worker(settings)
    return _RAY_WORKERS[token].pick(job)


# -- the engines ----------------------------------------------------------------------------------
OnResult = Callable[[PickJob, object], None]


def run_local(jobs: Sequence[PickJob], settings: Sequence[Setting], workers: int,
              on_result: OnResult, retries: int = RETRIES) -> EngineStats:
    """Run ``jobs`` in ``workers`` processes of this machine (in this process when 1).

    A worker that dies breaks the whole pool (``BrokenProcessPool``): the picks not yet back are
    sent again to a new pool, at most ``retries`` times in the run; each counts as a retry.
    """
    stats = EngineStats(workers=workers)
    if workers <= 1:
        worker = Worker(settings)
        for job in jobs:
            on_result(job, worker.pick(job))
        return stats
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # Workers forked from a fresh server process, not from this one: a process that has run a
    # ROS graph holds DDS threads and shared memory, and a worker forked from it (in the test
    # suite, after the ROS tests) died.
    context = multiprocessing.get_context('forkserver')
    pending = deque(jobs)
    broken = 0
    while pending:
        pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_pool_start,
                                   initargs=(list(settings),))
        running: dict = {}
        try:
            while pending or running:
                # a bounded window: results stream back while the rest waits here, not in the
                # pool's queue (which an interrupted run would have to drain)
                while pending and len(running) < 4 * workers:
                    job = pending.popleft()
                    running[pool.submit(_pool_pick, job)] = job
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    result = future.result()        # raises while the job is still `running`
                    on_result(running.pop(future), result)
        except BrokenProcessPool as exc:
            lost = sorted(running.values(), key=lambda j: j.index)
            broken += 1
            if broken > retries:
                raise RuntimeError(f'the local pool lost a worker {broken} times ({exc}); '
                                   f'{len(lost) + len(pending)} pick(s) not evaluated') from None
            stats.retries += len(lost)
            stats.notes.append(f'a worker died: {len(lost)} pick(s) sent again to a new pool')
            pending.extendleft(reversed(lost))
        finally:
            # interrupted: the picks not started are dropped, not waited for
            pool.shutdown(wait=not running, cancel_futures=True)
    return stats


def run_ray(jobs: Sequence[PickJob], settings: Sequence[Setting], workers: int,
            on_result: OnResult, retries: int = RETRIES,
            address: str | None = None) -> EngineStats:
    """Run ``jobs`` as Ray tasks, on a local Ray of ``workers`` CPUs or on a cluster.

    ``address`` is the cluster's (``ray start --head`` prints it; ``auto``: the one this machine
    belongs to).

    A task whose worker died (killed, out of memory, its node lost) is submitted again, at most
    ``retries`` times per pick; a pick lost more often is a :class:`PickNotRun` with the reason.
    """
    import ray
    from ray.exceptions import RayError, RayTaskError

    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
        else:
            # Local workers import iprompt_ros as this process does, also from a source tree.
            _export_import_path()
            # Ray starts its workers at nice 15, below everything else on the machine: beside any
            # other load a pick then took 10 times as long as in the local pool (measured here
            # beside two busy loops). A Ray of its own runs its picks at the local pool's priority.
            saved = os.environ.get('RAY_worker_niceness')
            os.environ.setdefault('RAY_worker_niceness', '0')     # read by the raylet it starts
            try:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                         configure_logging=False)
            finally:
                if saved is None:
                    del os.environ['RAY_worker_niceness']
    try:
        cpus = int(ray.cluster_resources().get('CPU', workers))
        stats = EngineStats(workers=cpus)
        task = ray.remote(num_cpus=1, max_retries=0)(evaluate_pick_task)
        token = uuid.uuid4().hex
        shared = ray.put(list(settings))
        pending = deque(jobs)
        attempts: dict[int, int] = {}
        running: dict = {}
        while pending or running:
            while pending and len(running) < 2 * cpus:
                job = pending.popleft()
                running[task.remote(token, shared, job)] = job
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                job = running.pop(ref)
                try:
                    result = ray.get(ref)
                except RayTaskError as exc:      # the task raised: not the worker's loss
                    result = PickNotRun(job.scene.name, job.target, job.mode,
                                        f'RayTaskError: {exc}')
                except RayError as exc:
                    attempts[job.index] = attempts.get(job.index, 0) + 1
                    if attempts[job.index] <= retries:
                        stats.retries += 1
                        pending.appendleft(job)
                        continue
                    stats.lost += 1
                    result = PickNotRun(job.scene.name, job.target, job.mode,
                                        f'worker lost {attempts[job.index]} times '
                                        f'({type(exc).__name__})')
                on_result(job, result)
        return stats
    finally:
        if started:
            ray.shutdown()


def run_jobs(engine: str, jobs: Sequence[PickJob], settings: Sequence[Setting], workers: int,
             on_result: OnResult, retries: int = RETRIES,
             address: str | None = None) -> EngineStats:
    """Run ``jobs`` on ``engine`` (one of :data:`ENGINES`)."""
    if engine == 'local':
        return run_local(jobs, settings, workers, on_result, retries)
    if engine == 'ray':
        return run_ray(jobs, settings, workers, on_result, retries, address)
    raise ValueError(f'unknown engine {engine!r}: one of {", ".join(ENGINES)}')


def evaluate_in_process(
    picks: list[tuple[Scene, str]],
    modes: tuple[str, ...] = MODES,
    jobs: int = 1,
    params=None,
    progress=None,
    perception: Perception | None = None,
) -> list[PickEvaluation | PickNotRun]:
    """Every ``(scene, target_id)`` pick in every mode, in ``jobs`` worker processes without ROS.

    The same physics and goal checks as ``harvester_sim_node`` (each worker holds one
    :class:`~iprompt_ros.sim.harvester.Harvester`). Results come in the order of ``picks`` x
    ``modes``: a :class:`PickEvaluation`, or a :class:`PickNotRun` when the pick could not be
    planned or run (``ran`` tells which). ``progress`` is called once per finished pick.
    ``perception`` (default: the truth) is what the planner is told; a pick's detector errors are
    seeded by its scene and target, the same in every mode and however the picks are shared out.
    The local engine runs them (``iprompt-evaluate`` also offers Ray).
    """
    from iprompt_ros.config.params import PlannerParams

    params = params if params is not None else PlannerParams.default()
    work = [PickJob(0, 0, scene, target, mode, zlib.crc32(f'{scene.name}/{target}'.encode()))
            for scene, target in picks for mode in modes]
    work = [dataclasses.replace(job, index=k) for k, job in enumerate(work)]
    results: list = [None] * len(work)

    def on_result(job: PickJob, result) -> None:
        results[job.index] = result
        if progress:
            progress()

    try:
        run_local(work, [Setting(params, perception)], jobs, on_result, retries=0)
    except RuntimeError as exc:
        done = sum(r is not None for r in results)
        raise RuntimeError(f'an evaluation worker died after {done} of {len(work)} picks: '
                           f'{exc}') from None
    return results


def _export_import_path() -> None:
    root = str(Path(__file__).resolve().parents[2])      # the folder iprompt_ros is found in
    paths = [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]
    if root not in paths:
        os.environ['PYTHONPATH'] = os.pathsep.join([root, *paths])
