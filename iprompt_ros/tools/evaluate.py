"""``iprompt-evaluate``: I-ProMP against no pushing and a vertical approach, pick by pick, over ROS.

For every mode (``iprompt``: the planner with SIP's pushes; ``no_push``: the planner with pushing off, its
ProMPs conditioned only at p_bs and the target; ``vertical``: a straight approach from below, sent by this
tool as a FollowJointTrajectory goal, no planner) the tool starts ``harvester_sim_node`` (headless, as fast
as it can), ``planner_node`` (on the simulation's clock; not for ``vertical``) and ``run_recorder_node``
(one bag per mode) as processes, and picks every ripe fruit of the chosen scenes: the bundled ones and
``--random`` seeded random clusters (written as scene files into the output directory and loaded by path).

Every pick starts from home in a freshly reset scene; in a scene with several ripe fruits the k-th pick's
scene lacks the k - 1 ripe fruits nearer home (as the harvester would find it after picking them), so every
target is tried in every mode whatever became of the others. Per pick the simulation's ``~/pick_report``
gives the outcome and Table I, the planner's ``~/plan_report`` the plan time and the pushes. A node that
dies or a pick that times out is a failed pick with its reason; the nodes are restarted and the run goes on.

Writes ``results.csv`` (a row per pick) and ``results.md`` (per mode: success, clean and contact rates,
target displacement, plan and execution times; docs/evaluation.md explains them), ``bags/<mode>/``,
``logs/<mode>/`` and ``scenes/`` under ``--output``.

Exit status: 0 when every pick ran (whatever its outcome), 3 when some could not be run (timeout, a node
died), 1 on a setup failure, 130 when interrupted (the picks done so far are written).
ROS_DOMAIN_ID comes from the environment (default 0); with ``--jobs N`` the modes run N at a time, each on
its own domain (ROS_DOMAIN_ID, ROS_DOMAIN_ID + 1, ...).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import queue
import shlex
import signal
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import yaml

from iprompt_ros.params import PlannerNodeParams
from iprompt_ros.scene import Scene
from iprompt_ros.sim.params import SimParams


def _import_quietly(module: str):
    """Import ``module`` with file descriptor 2 on /dev/null: pybullet prints its build time there from C."""
    import importlib

    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, 'w') as null:
            os.dup2(null.fileno(), 2)
        return importlib.import_module(module)
    finally:
        os.dup2(saved, 2)
        os.close(saved)


_evaluation = _import_quietly('iprompt_ros.evaluation')
KNOCK_TOLERANCE, MODES = _evaluation.KNOCK_TOLERANCE, _evaluation.MODES

#: The bundled scenes where the target is occluded from below (``--quick`` runs these).
OCCLUDED = ('c_iv', 'c_vi', 'fig7a', 'fig7b', 'fig7c')
QUICK_RANDOM = 2
#: Largest ROS_DOMAIN_ID Fast DDS accepts (UDP ports 7400 + 250 * domain).
MAX_DOMAIN = 232
#: How many times a mode's simulation and planner are restarted after a death or a timeout.
MAX_RESTARTS = 3
#: Wall seconds for the nodes to come up.
START_TIMEOUT = 60.0
#: Outcomes that say the harness, not the approach, failed: they make the exit status 3.
HARNESS_FAILURES = ('timeout', 'node_died', 'not_run', 'error')
CSV_FIELDS = ('scene', 'kind', 'target', 'mode', 'success', 'clean', 'contact', 'target_displacement_m',
              'target_max_displacement_m', 'plan_time_s', 'execution_s', 'others_inside', 'pushes', 'outcome',
              'reason')
SIM, PLANNER, RECORDER = 'harvester_sim_node', 'planner_node', 'run_recorder_node'
ACTION = f'/{SimParams.default().controller_name}/follow_joint_trajectory'
GOAL_TIME_TOLERANCE = PlannerNodeParams.default().goal_time_tolerance   # as planner_node's goals
#: Wall seconds a goal may run on after its pick was reported, before it is canceled.
GOAL_END = 5.0
DETECTION_MATCH = 0.005         # detections within this of the scene's rest positions are the new scene (m)
#: After the new scene's first detections, wait this long (wall s) for the planner to take them up: the
#: simulation runs far faster than real time, so three detection pairs pass in a few milliseconds.
SETTLE = 0.1
STALE_ATTEMPTS = 3


class SetupError(Exception):
    """The evaluation cannot start (bad option, missing package, nodes that do not come up)."""


class PickFailure(Exception):
    """The pick under way cannot be completed; ``outcome`` is one of the harness outcomes or ``refused``."""

    def __init__(self, outcome: str, reason: str, restart: bool = False) -> None:
        super().__init__(reason)
        self.outcome, self.reason, self.restart = outcome, reason, restart


class Stale(Exception):
    """The planner planned on detections from before the scene was loaded."""


class Stopped(Exception):
    """The user interrupted the run."""


# -- what is evaluated ------------------------------------------------------------------------------
@dataclass(frozen=True)
class PickSpec:
    """One pick to make in every mode.

    Attributes
    ----------
    scene : str
        Its label in the results: the bundled scene's name or ``random_<seed>``.
    source : str
        What the simulation's ``scene`` parameter is set to: a bundled name or a scene file's path.
    layout : Scene
        The scene the simulation loads (to recognise its detections, and for the vertical approach).
    target : str
        The ripe fruit nearest home: the one the planner goes for.
    """

    scene: str
    source: str
    layout: Scene
    target: str


@dataclass
class PickRow:
    """One pick's line of results.csv; NaN where a figure does not exist (no plan, not swallowed)."""

    scene: str
    target: str
    mode: str
    kind: str = ''
    success: bool = False
    clean: bool = False
    contact: bool = False
    target_displacement_m: float = math.nan
    target_max_displacement_m: float = math.nan
    plan_time_s: float = math.nan
    execution_s: float = math.nan
    others_inside: str = ''
    pushes: str = ''
    outcome: str = ''
    reason: str = ''

    def csv_row(self) -> dict[str, str]:
        out = {}
        for name, value in asdict(self).items():
            if isinstance(value, bool):
                value = 'true' if value else 'false'
            elif isinstance(value, float):
                value = '' if math.isnan(value) else f'{round(value, 9) + 0.0:.6g}'   # no 5.6e-17 noise
            out[name] = value
        return out


def home_position() -> np.ndarray:
    from iprompt_ros.params import PlannerParams
    return np.asarray(PlannerParams.default().arm.home_position, dtype=float)


def load_scenes(names: Sequence[str]) -> list[tuple[str, str, Scene]]:
    """``(label, source, scene)`` per bundled scene name or scene file; SetupError if one cannot be read."""
    from iprompt_ros.errors import IPrompError
    from iprompt_ros.resources import config_path, scene_paths

    loaded = []
    expanded: list[str] = []
    for name in names:
        folder = Path(name).expanduser()
        if folder.is_dir():
            files = sorted(folder.glob('*.yaml'))
            if not files:
                raise SetupError(f'--scenes {name}: the folder holds no scene file (*.yaml)')
            expanded += [str(f) for f in files]
        else:
            expanded.append(name)
    for name in expanded:
        path = Path(name).expanduser()
        source = str(path.resolve()) if path.is_file() else name
        if not path.is_file():
            path = config_path('scenes', f'{name}.yaml')
            if not path.is_file():
                bundled = ', '.join(p.stem for p in scene_paths())
                raise SetupError(f'unknown scene {name!r}: neither a file nor a bundled scene ({bundled})')
        try:
            scene = Scene.from_yaml(path)
        except (IPrompError, OSError) as exc:
            raise SetupError(str(exc)) from None
        if not scene.ripe_ids:
            raise SetupError(f'scene {name!r} has no ripe fruit to pick')
        loaded.append((scene.name, source, scene))
    return loaded


def pick_specs(scenes: Sequence[tuple[str, str, Scene]], random_seeds: Sequence[int],
               scene_dir: Path, clusters: Sequence[Scene] = ()) -> list[PickSpec]:
    """The picks of ``scenes`` (from :func:`load_scenes`) and of one random cluster per seed.

    Random clusters, and the scenes of later picks in scenes with several ripe fruits, are written into
    ``scene_dir`` as scene files.
    """
    from iprompt_ros.clusters import random_cluster

    home = home_position()
    specs: list[PickSpec] = []
    sources = list(scenes)
    if random_seeds:
        scene_dir.mkdir(parents=True, exist_ok=True)
    for seed in random_seeds:
        try:
            scene = random_cluster(int(seed))
        except RuntimeError as exc:             # no room for its neighbours: that seed gives no cluster
            raise SetupError(str(exc)) from None
        path = scene_dir / f'{scene.name}.yaml'
        write_scene(scene, path)
        sources.append((scene.name, str(path), Scene.from_yaml(path)))
    for scene in clusters:
        scene_dir.mkdir(parents=True, exist_ok=True)
        path = scene_dir / f'{scene.name}.yaml'
        write_scene(scene, path)
        sources.append((scene.name, str(path), Scene.from_yaml(path)))
    for label, source, scene in sources:
        order = sorted(scene.ripe_ids, key=lambda f: float(np.linalg.norm(scene.fruit(f).position - home)))
        for k, target in enumerate(order):
            layout = scene
            if k:
                # The k-th pick finds the scene without the ripe fruits nearer home (already picked).
                layout = scene.without(order[:k])
                path = scene_dir / f'{label}-without-{"-".join(order[:k])}.yaml'
                scene_dir.mkdir(parents=True, exist_ok=True)
                write_scene(layout, path)
                source = str(path)
                layout = Scene.from_yaml(path)
            specs.append(PickSpec(scene=label, source=source, layout=layout, target=target))
    return specs


def write_scene(scene: Scene, path: Path) -> None:
    data = scene.to_dict()
    path.write_text(f'# {scene.description or scene.name}, written by iprompt-evaluate\n'
                    + yaml.safe_dump(data, sort_keys=False, default_flow_style=None))


# -- reports ---------------------------------------------------------------------------------------
def judge(row: PickRow, knock_tolerance: float = KNOCK_TOLERANCE) -> PickRow:
    """Set ``clean`` (evaluation.PickEvaluation's definition) and, when it is not, the reason why."""
    displacement = row.target_displacement_m
    row.clean = _evaluation.clean_pick(row.success, row.others_inside, displacement, knock_tolerance)
    if not row.clean and not row.reason:
        why = []
        if not row.success:
            why.append(f'no fruit cut ({row.outcome})')
        if row.others_inside:
            why.append(f'{row.others_inside} in the funnel too')
        if displacement > knock_tolerance:
            why.append(f'target knocked {displacement * 1e3:.1f} mm before it was swallowed')
        row.reason = '; '.join(why)
    return row


def row_from_reports(spec: PickSpec, mode: str, pick_report, plan_report=None) -> PickRow:
    """A row from the simulation's pick report and the planner's plan report (iprompt_msgs)."""
    from iprompt_ros.ros.reports import detection_fruit_ids, neighbour_contact, pushed_fruits

    target = pick_report.target_id or spec.target
    row = PickRow(scene=spec.scene, target=target, mode=mode, success=bool(pick_report.success),
                  contact=neighbour_contact(pick_report),
                  target_displacement_m=float(pick_report.target_displacement),
                  target_max_displacement_m=float(pick_report.target_max_displacement),
                  execution_s=float(pick_report.execution_time),
                  others_inside=' '.join(pick_report.others_inside), outcome=pick_report.outcome)
    if plan_report is not None:
        row.plan_time_s = float(plan_report.plan_time)
        names = detection_fruit_ids(pick_report)
        row.pushes = ' '.join(f'{fruit or detection}:{direction[:-1]}'
                              for detection, fruit, direction in pushed_fruits(plan_report, names))
    judge(row)
    if target != spec.target:
        row.reason = '; '.join(filter(None, [row.reason, f'went for {target}, expected {spec.target}']))
    return row


# -- statistics and tables -------------------------------------------------------------------------
def _rate(flags: list[bool]) -> str:
    return f'{100.0 * sum(flags) / len(flags):.1f} % ({sum(flags)}/{len(flags)})' if flags else '-'


def _stat(values: list[float], how: Callable[[np.ndarray], float], scale: float, digits: int) -> str:
    finite = np.array([v for v in values if math.isfinite(v)], dtype=float)
    return f'{how(finite) * scale:.{digits}f}' if finite.size else '-'


def summary_table(rows: Sequence[PickRow], modes: Sequence[str]) -> str:
    """The per-mode Markdown table of results.md."""
    lines = ['| mode | picks | success | clean | contact | target displacement mean (mm) | max (mm) | '
             'plan time p50 (ms) | p99 (ms) | execution mean (s) |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for mode in modes:
        mine = [r for r in rows if r.mode == mode]
        displacement = [r.target_displacement_m for r in mine]
        plan = [r.plan_time_s for r in mine]
        lines.append(' | '.join([
            f'| {mode}', str(len(mine)), _rate([r.success for r in mine]), _rate([r.clean for r in mine]),
            _rate([r.contact for r in mine]), _stat(displacement, np.mean, 1e3, 1), _stat(displacement, np.max, 1e3, 1),
            _stat(plan, lambda a: np.percentile(a, 50), 1e3, 2), _stat(plan, lambda a: np.percentile(a, 99), 1e3, 2),
            _stat([r.execution_s for r in mine], np.mean, 1.0, 2)]) + ' |')
    return '\n'.join(lines)


def kind_table(rows: Sequence[PickRow], modes: Sequence[str]) -> str:
    """Clean rate per kind of cluster and mode, and what pushing buys against not pushing.

    Rows without a kind (bundled scenes, ``--random`` clusters) are left out. ``rescued``: of the picks
    where ``no_push`` is not clean, how many ``iprompt`` picks cleanly; ``spoiled``: of those where
    ``no_push`` is clean, how many ``iprompt`` does not.
    """
    kinds = [k for k in dict.fromkeys(r.kind for r in rows) if k]
    if not kinds:
        return ''
    compare = 'iprompt' in modes and 'no_push' in modes
    header = '| kind | clusters | ' + ' | '.join(f'{m} clean' for m in modes)
    header += ' | rescued | spoiled |' if compare else ' |'
    lines = [header, '|---|---|' + '---|' * (len(modes) + 2 * compare)]
    groups = [(k, [k]) for k in kinds] + [('all occluded', [k for k in kinds if k != 'control'])]
    for label, members in groups:
        mine = [r for r in rows if r.kind in members]
        by = {(r.scene, r.target, r.mode): r for r in mine}
        picks = list(dict.fromkeys((r.scene, r.target) for r in mine))
        cells = [_rate([by[(*p, m)].clean for p in picks if (*p, m) in by]) for m in modes]
        if compare:
            both = [p for p in picks if (*p, 'iprompt') in by and (*p, 'no_push') in by]
            failing = [p for p in both if not by[(*p, 'no_push')].clean]
            cleaned = [p for p in both if by[(*p, 'no_push')].clean]
            cells += [_rate([by[(*p, 'iprompt')].clean for p in failing]),
                      _rate([not by[(*p, 'iprompt')].clean for p in cleaned])]
        lines.append(f'| {label} | {len(picks)} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def _cell(row: PickRow | None) -> str:
    if row is None:
        return '-'
    if row.clean:
        return 'clean' + (f' (pushed {row.pushes})' if row.pushes else '')
    return ('cut, ' if row.success else '') + row.reason.replace('|', '/')


def scene_table(rows: Sequence[PickRow], modes: Sequence[str], scenes: Sequence[str]) -> str:
    """Scene x mode: what became of each pick."""
    lines = ['| scene | target | ' + ' | '.join(modes) + ' |', '|---|---|' + '---|' * len(modes)]
    seen = []
    for row in rows:
        if row.scene in scenes and (row.scene, row.target) not in seen:
            seen.append((row.scene, row.target))
    for scene, target in seen:
        by_mode = {r.mode: r for r in rows if r.scene == scene and r.target == target}
        lines.append(f'| {scene} | {target} | ' + ' | '.join(_cell(by_mode.get(m)) for m in modes) + ' |')
    return '\n'.join(lines)


def markdown(rows: Sequence[PickRow], modes: Sequence[str], bundled: Sequence[str], command: str,
             wall_s: float, notes: Sequence[str] = ()) -> str:
    random_scenes = sorted({r.scene for r in rows} - set(bundled))
    parts = ['# I-ProMP evaluation', '',
             f'`{command}`, {time.strftime("%Y-%m-%d %H:%M")}: {len({(r.scene, r.target) for r in rows})} '
             f'pick(s) per mode ({len(bundled)} scene(s) of --scenes, {len(random_scenes)} random cluster(s)), '
             f'{len(rows)} in all, wall time {wall_s:.0f} s. How to read it: docs/evaluation.md.', '',
             *[f'{note}\n' for note in notes], '## All picks', '', summary_table(rows, modes), '']
    by_kind = kind_table(rows, modes)
    if by_kind:
        parts += ['## Per kind of generated cluster (--clusters)', '', by_kind, '']
    groups = [('Bundled occluded scenes (' + ', '.join(s for s in OCCLUDED if s in bundled) + ')',
               [r for r in rows if r.scene in OCCLUDED and r.scene in bundled]),
              ('Scenes of --scenes', [r for r in rows if r.scene in bundled]),
              ('Random clusters (--random)', [r for r in rows if r.scene in random_scenes])]
    shown = [rows]
    for title, subset in groups:
        if subset and not any(len(subset) == len(other) and all(a is b for a, b in zip(subset, other))
                              for other in shown):
            shown.append(subset)
            parts += [f'## {title}', '', summary_table(subset, modes), '']
    if bundled:
        parts += ['## Scenes of --scenes, pick by pick', '', scene_table(rows, modes, bundled), '']
    failed = [r for r in rows if r.outcome in HARNESS_FAILURES]
    if failed:
        parts += ['## Picks the harness could not complete', '']
        parts += [f'- {r.scene} / {r.target} / {r.mode}: {r.outcome}: {r.reason}' for r in failed] + ['']
    return '\n'.join(parts)


def write_csv(rows: Sequence[PickRow], path: Path) -> None:
    with path.open('w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for row in rows:
            writer.writerow(row.csv_row())


def read_csv(path: Path) -> list[PickRow]:
    """results.csv back into rows (for comparing runs)."""
    types = {f.name: f.type for f in fields(PickRow)}
    rows = []
    with path.open(newline='') as stream:
        for record in csv.DictReader(stream):
            values = {}
            for name, text in record.items():
                kind = types.get(name)
                if kind in ('bool', bool):
                    values[name] = text == 'true'
                elif kind in ('float', float):
                    values[name] = math.nan if text == '' else float(text)
                elif kind is not None:
                    values[name] = text
            rows.append(PickRow(**values))
    return rows


# -- processes -------------------------------------------------------------------------------------
class Children:
    """The node processes of one mode, each in its own session with its log file."""

    def __init__(self, log_dir: Path, env: dict[str, str]) -> None:
        self.log_dir, self.env = log_dir, env
        self.processes: dict[str, subprocess.Popen] = {}
        self.starts: dict[str, int] = {}

    def start(self, name: str, arguments: list[str]) -> None:
        self.starts[name] = self.starts.get(name, 0) + 1
        suffix = '' if self.starts[name] == 1 else f'.{self.starts[name]}'
        log = (self.log_dir / f'{name}{suffix}.log').open('w')
        try:
            self.processes[name] = subprocess.Popen(
                [sys.executable, '-m', f'iprompt_ros.nodes.{name}', '--ros-args', *arguments], env=self.env,
                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        finally:
            log.close()

    def log(self, name: str) -> Path:
        count = self.starts.get(name, 1)
        return self.log_dir / (f'{name}.log' if count == 1 else f'{name}.{count}.log')

    def dead(self, names: Sequence[str]) -> tuple[str, int] | None:
        for name in names:
            process = self.processes.get(name)
            if process is not None and process.poll() is not None:
                return name, process.returncode
        return None

    def stop(self, names: Sequence[str] | None = None, grace: float = 10.0) -> None:
        """SIGINT (the nodes' clean exit; the recorder finishes its bag), then SIGKILL after ``grace`` s."""
        chosen = [n for n in (names or list(self.processes)) if n in self.processes]
        for name in chosen:
            process = self.processes[name]
            if process.poll() is None:
                try:
                    os.killpg(process.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + grace
        for name in chosen:
            process = self.processes.pop(name)
            try:
                process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(process.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                process.wait()


# -- one mode --------------------------------------------------------------------------------------
class Lane:
    """Runs every pick in one mode: its own nodes, on its own ROS domain, recorded into one bag."""

    def __init__(self, mode: str, specs: Sequence[PickSpec], domain: int, output: Path, timeout: float,
                 stop: threading.Event, on_pick: Callable[[PickRow], None]) -> None:
        self.mode, self.specs, self.domain, self.timeout = mode, list(specs), domain, timeout
        self.stop_event, self.on_pick = stop, on_pick
        self.bag = output / 'bags' / mode
        self.log_dir = output / 'logs' / mode
        env = dict(os.environ)
        env.update(ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self.children = Children(self.log_dir, env)
        self.nodes = (SIM,) if mode == 'vertical' else (SIM, PLANNER)
        self.rows: list[PickRow] = []
        self.restarts = 0
        self.retries = 0                # picks tried again: the planner had not yet taken up the new scene
        self.recorder_lost = ''
        self._planner = None

    # ROS set-up ------------------------------------------------------------------------------------
    def _init_ros(self) -> None:
        import rclpy
        from action_msgs.msg import GoalStatusArray
        from action_msgs.srv import CancelGoal
        from iprompt_msgs.msg import PickReport, PlanReport
        from rclpy.action import ActionClient
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from rcl_interfaces.srv import SetParameters
        from std_srvs.srv import SetBool, Trigger
        from control_msgs.action import FollowJointTrajectory

        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f'iprompt_evaluate_{self.mode}', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pick_reports: list = []
        self.plan_reports: list = []
        self.goal_status: dict[bytes, int] = {}     # latest action_msgs/GoalStatus per goal id
        node = self.node
        node.create_subscription(PickReport, f'/{SIM}/pick_report', self.pick_reports.append, latched)
        node.create_subscription(PlanReport, f'/{PLANNER}/plan_report', self.plan_reports.append, 10)
        status_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(GoalStatusArray, f'{ACTION}/_action/status', self._on_status, status_qos)
        self.set_parameters = node.create_client(SetParameters, f'/{SIM}/set_parameters')
        self.reset = node.create_client(Trigger, f'/{SIM}/reset')
        self.pick_next = node.create_client(Trigger, f'/{PLANNER}/pick_next')
        self.set_pushing = node.create_client(SetBool, f'/{PLANNER}/set_pushing')
        self.action = ActionClient(node, FollowJointTrajectory, ACTION)
        self.cancel = node.create_client(CancelGoal, f'{ACTION}/_action/cancel_goal')

    def _on_status(self, message) -> None:
        for status in message.status_list:
            self.goal_status[bytes(status.goal_info.goal_id.uuid)] = status.status

    def _close_ros(self) -> None:
        try:
            self.action.destroy()
            self.executor.shutdown()
            self.node.destroy_node()
        finally:
            self.context.try_shutdown()

    # waiting -----------------------------------------------------------------------------------------
    def _wait(self, condition: Callable[[], bool], seconds: float, what: str) -> None:
        """Serve callbacks until ``condition()``; PickFailure on a dead node or after ``seconds``."""
        deadline = time.monotonic() + seconds
        while not condition():
            if self.stop_event.is_set():
                raise Stopped()
            dead = self.children.dead(self.nodes)
            if dead is not None:
                name, code = dead
                raise PickFailure('node_died', f'{name} exited with code {code} while waiting for {what} '
                                               f'(log: {self.children.log(name)})', restart=True)
            if time.monotonic() > deadline:
                raise PickFailure('timeout', f'timed out after {seconds:g} s waiting for {what}', restart=True)
            self.executor.spin_once(timeout_sec=0.02)

    def _pause(self, seconds: float, what: str) -> None:
        until = time.monotonic() + seconds
        self._wait(lambda: time.monotonic() >= until, seconds + 1.0, what)

    def _call(self, client, request, what: str, seconds: float = 20.0, resend: float | None = None):
        """Call a service; an idempotent one (``resend`` s) is asked again while it does not answer.

        A node killed outright stays in the graph until its lease runs out, so a request can go to that ghost
        (and be lost) before the restarted node is matched.
        """
        if not client.service_is_ready():
            self._wait(client.service_is_ready, seconds, f'service {client.srv_name}')
        deadline = time.monotonic() + seconds
        futures = [client.call_async(request)]
        while True:
            step = resend if resend is not None else seconds
            try:
                self._wait(lambda: any(f.done() for f in futures), min(step, max(0.0, deadline - time.monotonic())),
                           what)
                break
            except PickFailure as exc:
                if exc.outcome != 'timeout' or resend is None or time.monotonic() >= deadline:
                    if exc.outcome == 'timeout':
                        exc.reason = f'timed out after {seconds:g} s waiting for {what}'
                    raise
                futures.append(client.call_async(request))
        future = next(f for f in futures if f.done())
        for other in futures:
            if other is not future:
                client.remove_pending_request(other)
        if future.result() is None:
            raise PickFailure('error', f'{what}: {future.exception()}', restart=True)
        return future.result()

    # nodes -------------------------------------------------------------------------------------------
    def _start_nodes(self) -> None:
        # The first scene from the start: an empty world makes the planner log every empty detection pair.
        self.children.start(SIM, ['-p', 'real_time_factor:=0.0', '-p', 'gui:=false',
                                  '-p', f'scene:={self.specs[0].source}'])
        if PLANNER in self.nodes:
            self.children.start(PLANNER, ['-p', 'use_sim_time:=true', '-p', 'plan_on_detections:=false',
                                          '-p', f'sip.pushing:={"true" if self.mode == "iprompt" else "false"}'])
        self._wait(self.reset.service_is_ready, START_TIMEOUT, f'{SIM} to come up')
        self._wait(self.set_parameters.service_is_ready, START_TIMEOUT, f'{SIM} parameters')
        from std_srvs.srv import Trigger
        self._call(self.reset, Trigger.Request(), f'{SIM}/reset', START_TIMEOUT, resend=2.0)   # it serves
        if PLANNER in self.nodes:
            self._wait(self.pick_next.service_is_ready, START_TIMEOUT, f'{PLANNER} to come up')
            from std_srvs.srv import SetBool
            answer = self._call(self.set_pushing, SetBool.Request(data=self.mode == 'iprompt'),
                                f'{PLANNER}/set_pushing', resend=2.0)
            if not answer.success:
                raise SetupError(f'{PLANNER} refused set_pushing: {answer.message}')
        else:
            self._wait(lambda: self.action.server_is_ready(), START_TIMEOUT, f'the action server {ACTION}')

    def _restart(self, reason: str) -> bool:
        if self.restarts >= MAX_RESTARTS:
            return False
        self.restarts += 1
        self.children.stop(self.nodes)
        try:
            self._start_nodes()
        except PickFailure as exc:
            self.restarts = MAX_RESTARTS
            self._not_run = f'the nodes did not come back after {reason}: {exc.reason}'
            return False
        return True

    def _recorder_listening(self) -> bool:
        return any(info.node_name == RECORDER
                   for info in self.node.get_subscriptions_info_by_topic(f'/{SIM}/pick_report'))

    # picks ---------------------------------------------------------------------------------------------
    def _load(self, spec: PickSpec) -> float:
        """Load ``spec``'s scene and wait until its detections flow; their first stamp (sim s)."""
        from geometry_msgs.msg import PoseArray
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters
        from std_srvs.srv import Trigger

        value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=spec.source)
        request = SetParameters.Request(parameters=[Parameter(name='scene', value=value)])
        result = self._call(self.set_parameters, request, f'{SIM}: set scene', resend=2.0).results[0]
        if not result.successful:
            raise PickFailure('error', f'{SIM} refused the scene {spec.source}: {result.reason}')
        answer = self._call(self.reset, Trigger.Request(), f'{SIM}/reset', resend=2.0)
        if not answer.success:
            raise PickFailure('error', f'{SIM}/reset: {answer.message}')
        expected = spec.layout.positions
        latest: dict[str, object] = {}
        pairs: list[float] = []

        def on(kind: str, message) -> None:
            latest[kind] = message
            ripe, unripe = latest.get('ripe'), latest.get('unripe')
            if ripe is None or unripe is None or ripe.header.stamp != unripe.header.stamp:
                return
            seen = np.array([[p.position.x, p.position.y, p.position.z] for p in [*ripe.poses, *unripe.poses]])
            stamp = ripe.header.stamp.sec + ripe.header.stamp.nanosec * 1e-9
            if pairs or (len(seen) == len(expected) and np.all(
                    np.min(np.linalg.norm(expected[:, None] - seen[None], axis=2), axis=1) < DETECTION_MATCH)):
                pairs.append(stamp)
            latest.clear()

        subscriptions = [self.node.create_subscription(PoseArray, f'fruits/{kind}',
                                                       lambda m, k=kind: on(k, m), 10) for kind in ('ripe', 'unripe')]
        try:
            # Three pairs of the new scene: by then the planner (same stream) holds it too.
            self._wait(lambda: len(pairs) >= 3, 20.0, f'detections of {spec.scene}')
            self._pause(SETTLE, f'{PLANNER} to take up the detections')
        finally:
            for subscription in subscriptions:
                self.node.destroy_subscription(subscription)
        return pairs[0]

    def _pick_report(self, since: float):
        for report in self.pick_reports:
            if report.start_time.sec + report.start_time.nanosec * 1e-9 >= since - 1e-6:
                return report
        return None

    def _planned_pick(self, spec: PickSpec, since: float) -> PickRow:
        from std_srvs.srv import Trigger

        known = set(self.goal_status)
        for _ in range(50):
            answer = self._call(self.pick_next, Trigger.Request(), f'{PLANNER}/pick_next')
            if answer.success or 'in progress' not in answer.message:
                break
            self._pause(0.1, f'{PLANNER} to end its last pick')    # that goal's result is on its way
        if not answer.success and answer.message in ('no ripe fruit detected', 'no detections yet'):
            raise Stale(f'{PLANNER} had not yet taken up the new scene: {answer.message}')
        if not answer.success:
            return judge(PickRow(scene=spec.scene, target=spec.target, mode=self.mode, outcome='no_plan',
                                 reason=f'{PLANNER}: {answer.message}'))

        # plan_on_detections is off: the first plan report after pick_next is this pick's.
        self._wait(lambda: bool(self.plan_reports), 10.0, f'the plan report of {spec.scene}')
        plan = self.plan_reports[0]
        planned_from = plan.detections_stamp.sec + plan.detections_stamp.nanosec * 1e-9
        if not planned_from >= since - 1e-6:
            goal = self._new_goal(known, 5.0)
            if goal is not None:
                self._end_goal(goal, 0.0)
            raise Stale(f'{PLANNER} planned on detections of {planned_from:.3f} s, before the scene was loaded '
                        f'(first detected at {since:.3f} s)')
        refused_at: list[float] = []

        def ended() -> list[bytes]:        # this pick's goal, once terminal (SUCCEEDED 4, CANCELED 5, ABORTED 6)
            return [goal for goal, status in self.goal_status.items() if goal not in known and status >= 4]

        def done() -> bool:
            if self._pick_report(since) is not None:
                return True
            if not refused_at and ended():
                refused_at.append(time.monotonic())
            return bool(refused_at) and time.monotonic() - refused_at[0] > 2.0

        self._wait(done, self.timeout, f'the pick report of {spec.scene}')
        report = self._pick_report(since)
        if report is None:
            goal = ended()[0]
            return judge(PickRow(scene=spec.scene, target=spec.target, mode=self.mode, outcome='refused',
                                 plan_time_s=float(plan.plan_time),
                                 reason=self._refusal(goal)))
        goal = self._new_goal(known, 5.0)
        if goal is not None:
            self._end_goal(goal, GOAL_END)
        return row_from_reports(spec, self.mode, report, plan)

    def _new_goal(self, known: set[bytes], seconds: float) -> bytes | None:
        """The id of the goal that appears in the action's status beside ``known`` (None after ``seconds``)."""
        def new() -> list[bytes]:
            return [goal for goal in self.goal_status if goal not in known]

        try:
            self._wait(lambda: bool(new()), seconds, 'the goal to show in the action status')
        except PickFailure as exc:
            if exc.outcome != 'timeout':
                raise
            return None
        return new()[0]

    def _end_goal(self, goal: bytes, seconds: float) -> None:
        """Let ``goal`` end within ``seconds``, else cancel it (the arm holds, the goal ends CANCELED).

        A pick reports when it is decided; its goal can run on (a missed target waits out its goal tolerance).
        The next ``~/reset`` would abort it, and an aborted goal is an error to its client; a cancel is not.
        """
        from action_msgs.msg import GoalInfo
        from action_msgs.srv import CancelGoal
        from unique_identifier_msgs.msg import UUID

        def ended() -> bool:
            return self.goal_status.get(goal, 0) >= 4          # SUCCEEDED 4, CANCELED 5, ABORTED 6

        try:
            self._wait(ended, seconds, 'the goal to end')
            return
        except PickFailure as exc:
            if exc.outcome != 'timeout':
                raise
        request = CancelGoal.Request(goal_info=GoalInfo(goal_id=UUID(uuid=list(goal))))
        self._call(self.cancel, request, f'{ACTION}: cancel goal {goal.hex()[:8]}')
        self._wait(ended, 10.0, f'goal {goal.hex()[:8]} to end after its cancel')

    def _refusal(self, goal: bytes) -> str:
        """Why the simulation refused a goal, from its log (the planner is the client, not this tool)."""
        label = f'goal {goal.hex()[:8]} refused'
        try:
            for line in self.children.log(SIM).read_text(errors='replace').splitlines():
                if label in line:
                    return 'the controller ' + line.split(']: ', 1)[-1]
        except OSError:
            pass
        return f'the controller ended the goal without a pick (see {self.children.log(SIM)})'

    def _vertical_pick(self, spec: PickSpec, since: float) -> PickRow:
        from builtin_interfaces.msg import Duration
        from control_msgs.action import FollowJointTrajectory
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        from iprompt_ros.errors import IPrompError
        from iprompt_ros.planner import IProMPPlanner
        from iprompt_ros.ros.conversions import duration

        if self._planner is None:
            self._planner = IProMPPlanner()
        planner = self._planner
        try:
            path = _evaluation._vertical_trajectory(planner, np.asarray(planner.params.arm.home_position, dtype=float),
                                        spec.layout.fruit(spec.target).position)
        except IPrompError as exc:
            return judge(PickRow(scene=spec.scene, target=spec.target, mode=self.mode, outcome='no_plan',
                                 reason=f'no vertical approach: {exc}'))
        message = JointTrajectory(joint_names=list(planner.params.arm.joint_names))
        for t, q, qd in zip(path.times.tolist(), path.positions.tolist(), path.velocities.tolist()):
            d = duration(t)
            message.points.append(JointTrajectoryPoint(positions=q, velocities=qd,
                                                       time_from_start=Duration(sec=d.sec, nanosec=d.nanosec)))
        goal = FollowJointTrajectory.Goal(trajectory=message, goal_time_tolerance=duration(GOAL_TIME_TOLERANCE))
        sent = self.action.send_goal_async(goal)
        self._wait(sent.done, 10.0, 'the controller to take the goal')
        handle = sent.result()
        if handle is None or not handle.accepted:
            return judge(PickRow(scene=spec.scene, target=spec.target, mode=self.mode, outcome='refused',
                                 reason='the controller rejected the goal'))
        result = handle.get_result_async()
        ended: list[float] = []

        def done() -> bool:
            if self._pick_report(since) is not None:
                return True
            if result.done() and not ended:
                ended.append(time.monotonic())
            return bool(ended) and time.monotonic() - ended[0] > 2.0

        self._wait(done, self.timeout, f'the pick report of {spec.scene}')
        report = self._pick_report(since)
        if report is None:
            outcome = result.result().result
            return judge(PickRow(scene=spec.scene, target=spec.target, mode=self.mode, outcome='refused',
                                 reason=f'the controller: error_code {outcome.error_code}: {outcome.error_string}'))
        self._end_goal(bytes(handle.goal_id.uuid), GOAL_END)
        return row_from_reports(spec, self.mode, report)

    def _one(self, spec: PickSpec) -> PickRow:
        for attempt in range(STALE_ATTEMPTS):
            self.pick_reports.clear()
            self.plan_reports.clear()
            since = self._load(spec)
            if self.mode == 'vertical':
                return self._vertical_pick(spec, since)
            try:
                return self._planned_pick(spec, since)
            except Stale as exc:
                reason = str(exc)             # its goal is canceled: load the scene again and retry
                self.retries += 1
        raise PickFailure('error', f'{reason}, {STALE_ATTEMPTS} times')

    # the lane ----------------------------------------------------------------------------------------
    def run(self) -> list[PickRow]:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self._not_run = ''
        self._init_ros()
        try:
            self.children.start(RECORDER, ['-p', f'output:={self.bag.parent}', '-p', f'bag_name:={self.mode}'])
            try:
                self._start_nodes()
                self._wait(self._recorder_listening, 20.0, f'{RECORDER} to subscribe')
            except PickFailure as exc:
                raise SetupError(f'{self.mode}: {exc.reason}') from None
            for spec in self.specs:
                if self.stop_event.is_set():
                    raise Stopped()
                if self._not_run:
                    row = PickRow(scene=spec.scene, target=spec.target, mode=self.mode, outcome='not_run',
                                  reason=self._not_run)
                else:
                    try:
                        row = self._one(spec)
                    except PickFailure as exc:
                        row = PickRow(scene=spec.scene, target=spec.target, mode=self.mode, outcome=exc.outcome,
                                      reason=exc.reason)
                        if exc.restart and not self._restart(exc.reason):
                            self._not_run = self._not_run or (f'not run: {MAX_RESTARTS} restarts used up, last '
                                                              f'after: {exc.reason}')
                    except (Stopped, SetupError):
                        raise
                    except Exception as exc:  # noqa: BLE001 - one pick's unexpected failure, not the run's
                        row = PickRow(scene=spec.scene, target=spec.target, mode=self.mode, outcome='error',
                                      reason=f'{type(exc).__name__}: {exc}')
                    judge(row)
                if self.children.dead([RECORDER]) and not self.recorder_lost:
                    name, code = self.children.dead([RECORDER])
                    self.recorder_lost = (f'{RECORDER} exited with code {code}: {self.bag} may be incomplete '
                                          f'(iprompt-bag recover; log {self.children.log(RECORDER)})')
                self.rows.append(row)
                self.on_pick(row)
        finally:
            try:
                self._close_ros()
            finally:
                # The publishers first; the recorder then has a moment to store what it has received.
                self.children.stop(self.nodes)
                time.sleep(1.0)
                self.children.stop()
        return self.rows


# -- the run ---------------------------------------------------------------------------------------
@dataclass
class Run:
    rows: list[PickRow] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    retries: int = 0
    error: str = ''
    interrupted: bool = False


def row_from_evaluation(spec: PickSpec, evaluation) -> PickRow:
    """A row from an in-process pick (:class:`~iprompt_ros.evaluation.PickEvaluation`), or from the
    ``(scene, target, mode, reason)`` of a pick that could not be planned or run."""
    if isinstance(evaluation, tuple):
        _, _, mode, reason = evaluation
        outcome = 'not_pickable' if reason.startswith('NotPickableError') else 'refused'
        return PickRow(scene=spec.scene, target=spec.target, mode=mode, outcome=outcome, reason=reason)
    result = evaluation.result
    row = PickRow(scene=spec.scene, target=spec.target, mode=evaluation.mode, success=result.success,
                  contact=evaluation.contact, target_displacement_m=result.target_displacement,
                  target_max_displacement_m=result.target_max_displacement,
                  plan_time_s=evaluation.plan_time_s, execution_s=evaluation.execution_s,
                  others_inside=' '.join(result.others_inside), outcome=result.outcome,
                  pushes=' '.join(evaluation.pushed))
    return judge(row)


def run_in_process(specs: Sequence[PickSpec], modes: Sequence[str], jobs: int, progress: bool = True) -> Run:
    """Every pick in every mode without ROS (``--in-process``), ``jobs`` worker processes."""
    from tqdm import tqdm

    from iprompt_ros.evaluation import evaluate_in_process

    with tqdm(total=len(specs) * len(modes), unit='pick', desc='evaluating in process', file=sys.stderr,
              disable=not progress, dynamic_ncols=True, mininterval=0.2) as bar:
        results = evaluate_in_process([(spec.layout, spec.target) for spec in specs], tuple(modes),
                                      jobs=jobs, progress=lambda: bar.update(1))
    rows = [row_from_evaluation(spec, result)
            for spec, result in zip((spec for spec in specs for _ in modes), results)]
    return Run(rows=rows)


def run(specs: Sequence[PickSpec], modes: Sequence[str], output: Path, timeout: float, jobs: int,
        base_domain: int, progress: bool = True) -> Run:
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
            bar.set_postfix_str(f'{row.mode} {row.scene}; clean ' + ' '.join(f'{m} {clean[m]}' for m in modes),
                                refresh=False)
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
            lane = Lane(mode, specs, domain, output, timeout, stop, on_pick)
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

    threads = [threading.Thread(target=work, args=(mode,), name=f'lane-{mode}', daemon=True) for mode in modes]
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
    outcome.rows.sort(key=lambda r: (order.get((r.scene, r.target), len(order)), modes.index(r.mode)))
    return outcome


def _list(text: str) -> list[str]:
    return [item.strip() for item in text.split(',') if item.strip()]


def parse_arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    from iprompt_ros.resources import scene_paths

    parser = argparse.ArgumentParser(prog='iprompt-evaluate', description=__doc__.split('\n\n')[0].strip('`'),
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog='docs/evaluation.md describes what is measured.')
    parser.add_argument('--scenes', help='comma-separated bundled scene names, scene files or folders of '
                        'scene files (default: every bundled scene; "" for none)')
    parser.add_argument('--clusters', metavar='SPLIT:N[:START]',
                        help='also N generated occluded clusters of the split tuning or held_out '
                        '(iprompt_ros.clusters: kinds below/front/side/above/mixed/control in turn), seeds '
                        'START, START+1, ... of the split (default 0)')
    parser.add_argument('--in-process', action='store_true',
                        help='no ROS graph: the same physics and goal checks as harvester_sim_node, in '
                        '--jobs worker processes (default: over ROS, as the nodes run)')
    parser.add_argument('--random', type=int, metavar='N', help='also N seeded random clusters (default 20; 0 '
                        'when --scenes or --clusters is given)')
    parser.add_argument('--seed', type=int, default=0, help='the random clusters use seeds S, S+1, ... (default 0)')
    parser.add_argument('--modes', default=','.join(MODES), help=f'comma-separated, of {",".join(MODES)} (default all)')
    parser.add_argument('--output', type=Path, help='results, bags, logs and scenes go here '
                        '(default runs/evaluate-<timestamp>)')
    parser.add_argument('--quick', action='store_true', help=f'CI size: {",".join(OCCLUDED)} and {QUICK_RANDOM} random '
                        'clusters, every mode, a 30 s pick timeout')
    parser.add_argument('--jobs', type=int, default=1, help='modes run at once, each on its own ROS domain '
                        '(ROS_DOMAIN_ID + k); with --in-process, worker processes; default 1')
    parser.add_argument('--timeout', type=float, help='wall seconds one pick may take (default 60; --quick 30)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = parser.parse_args(argv)
    chosen = args.scenes is not None or args.clusters
    if args.scenes is None:
        args.scenes = ','.join(OCCLUDED) if args.quick else ','.join(p.stem for p in scene_paths())
    if args.random is None:      # random clusters are added to the default set only, not to a chosen one
        args.random = 0 if chosen else QUICK_RANDOM if args.quick else 20
    if args.timeout is None:
        args.timeout = 30.0 if args.quick else 60.0
    if args.random < 0:
        parser.error('--random must be >= 0')
    if args.timeout <= 0:
        parser.error('--timeout must be positive')
    if not 1 <= args.jobs <= (64 if args.in_process else len(MODES)):
        parser.error(f'--jobs must be 1 to {64 if args.in_process else len(MODES)}')
    args.cluster_split, args.cluster_count, args.cluster_start = None, 0, 0
    if args.clusters:
        from iprompt_ros.clusters import SPLITS
        parts = args.clusters.split(':')
        try:
            if len(parts) not in (2, 3) or parts[0] not in SPLITS:
                raise ValueError
            args.cluster_split, args.cluster_count = parts[0], int(parts[1])
            args.cluster_start = int(parts[2]) if len(parts) == 3 else 0
            if args.cluster_count < 0 or args.cluster_start < 0:
                raise ValueError
        except ValueError:
            parser.error(f'--clusters {args.clusters!r}: give SPLIT:N or SPLIT:N:START with SPLIT one of '
                         f'{", ".join(SPLITS)} and N, START >= 0')
    return args


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print('iprompt-evaluate: interrupted', file=sys.stderr)
        return 130


def _main(argv: Sequence[str] | None) -> int:
    began = time.monotonic()
    args = parse_arguments(argv)
    command = shlex.join(['iprompt-evaluate', *(sys.argv[1:] if argv is None else argv)])
    try:
        modes = _list(args.modes)
        unknown = [m for m in modes if m not in MODES]
        if unknown or not modes or len(set(modes)) != len(modes):
            raise SetupError(f'--modes {args.modes!r}: give each of {", ".join(MODES)} at most once')
        modes = [m for m in MODES if m in modes]
        try:
            base_domain = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
        except ValueError:
            raise SetupError(f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]!r} is not a number') from None
        jobs = args.jobs if args.in_process else min(args.jobs, len(modes))
        if not args.in_process and (base_domain < 0 or base_domain + jobs - 1 > MAX_DOMAIN):
            raise SetupError(f'--jobs {jobs} needs ROS domains {base_domain} to {base_domain + jobs - 1}; '
                             f'Fast DDS takes 0 to {MAX_DOMAIN}')
        try:
            import tqdm  # noqa: F401
            if not args.in_process:
                import control_msgs.action  # noqa: F401
                import rclpy  # noqa: F401
        except ImportError as exc:
            raise SetupError(f'{exc.name} cannot be imported ({exc}): run `make setup` or source ROS 2 Jazzy') from None
        bundled = load_scenes(_list(args.scenes))
        if not bundled and not args.random and not args.cluster_count:
            raise SetupError('nothing to evaluate: no scenes and --random 0')
        output = (args.output or Path('runs') / f'evaluate-{time.strftime("%Y%m%d-%H%M%S")}').resolve()
        existing = [output / name for name in ('results.csv', 'bags', 'logs') if (output / name).exists()]
        if existing:
            raise SetupError(f'{existing[0]} exists already: give a new --output directory')
        try:
            output.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SetupError(f'cannot create {output}: {exc.strerror}') from None
        clusters = []
        if args.cluster_split:
            from iprompt_ros.clusters import cluster_set
            clusters = cluster_set(args.cluster_split, args.cluster_count, args.cluster_start)
        specs = pick_specs(bundled, range(args.seed, args.seed + args.random), output / 'scenes', clusters)
    except SetupError as exc:
        print(f'iprompt-evaluate: {exc}', file=sys.stderr)
        return 1
    print(f'evaluating {len(specs)} pick(s) x {len(modes)} mode(s) ({", ".join(modes)}); '
          f'ROS_DOMAIN_ID={base_domain}' + (f'..{base_domain + jobs - 1}' if jobs > 1 else '') +
          f'; output {output}', flush=True)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        if args.in_process:
            result = run_in_process(specs, modes, jobs, progress=not args.no_progress)
        else:
            result = run(specs, modes, output, args.timeout, jobs, base_domain, progress=not args.no_progress)
    finally:
        signal.signal(signal.SIGTERM, previous)
    kinds = {spec.scene: spec.layout.kind for spec in specs}
    for row in result.rows:
        row.kind = kinds.get(row.scene, '')
    wall = time.monotonic() - began
    labels = [label for label, _, _ in bundled]
    write_csv(result.rows, output / 'results.csv')
    notes = list(result.warnings)
    if result.retries:
        notes.append(f'{result.retries} pick(s) were loaded and tried again: the planner had planned on the '
                     'previous scene\'s detections (their first tries are not counted).')
    if jobs > 1:
        notes.append(f'{jobs} modes ran at once (--jobs): on a machine with few cores that slows planning, so '
                     'plan times read higher than in a run with --jobs 1.')
    (output / 'results.md').write_text(markdown(result.rows, modes, labels, command, wall, notes))
    print()
    print(summary_table(result.rows, modes))
    by_kind = kind_table(result.rows, modes)
    if by_kind:
        print()
        print(by_kind)
    print()
    print(f'{len(result.rows)} pick(s) in {wall:.0f} s; results: {output / "results.csv"}, {output / "results.md"}')
    bags = [output / 'bags' / m for m in modes if (output / 'bags' / m).is_dir()]
    if bags:
        print(f'bags (one per mode, iprompt-bag info <dir>): {", ".join(str(b) for b in bags)}')
    if not args.in_process:
        print(f'node logs: {output / "logs"}')
    for warning in result.warnings:
        print(f'iprompt-evaluate: warning: {warning}', file=sys.stderr)
    if result.error:
        print(f'iprompt-evaluate: {result.error}', file=sys.stderr)
        return 1
    if result.interrupted:
        print('iprompt-evaluate: interrupted; the picks done so far are written', file=sys.stderr)
        return 130
    harness = sum(r.outcome in HARNESS_FAILURES for r in result.rows)
    if harness:
        print(f'iprompt-evaluate: {harness} pick(s) could not be run (see the reason column)', file=sys.stderr)
        return 3
    return 0


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt()


if __name__ == '__main__':
    sys.exit(main())
