"""An evaluation's results: a row per pick (results.csv) and the Markdown tables of results.md.

Each row says whether the pick is clean and why not.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from iprompt_ros.evaluation import in_process as _evaluation
from iprompt_ros.evaluation.in_process import KNOCK_TOLERANCE
from iprompt_ros.evaluation.picks import PickSpec
from iprompt_ros.sim.metrics import cycle_time, picks_per_hour

#: The bundled scenes where the target is occluded from below (``--quick`` runs these).
OCCLUDED = ('c_iv', 'c_vi', 'fig7a', 'fig7b', 'fig7c')
#: Outcomes that say the harness, not the approach, failed: they make the exit status 3.
HARNESS_FAILURES = ('timeout', 'node_died', 'not_run', 'error')
#: The columns measured on the wall clock: the only ones two runs of one command may differ in.
WALL_CLOCK_FIELDS = ('plan_time_s', 'cycle_s')
CSV_FIELDS = (
    'scene',
    'kind',
    'target',
    'mode',
    'success',
    'clean',
    'contact',
    'target_displacement_m',
    'target_max_displacement_m',
    'plan_time_s',
    'execution_s',
    'cycle_s',
    'others_inside',
    'pushes',
    'replans',
    'outcome',
    'reason',
    'perception',
)


@dataclass
class PickRow:
    """One pick's line of results.csv.

    A figure that does not exist is NaN (no plan, not swallowed).
    """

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
    cycle_s: float = math.nan       # sim.metrics.cycle_time: plan time + execution to the cut
    others_inside: str = ''
    pushes: str = ''
    replans: int = 0                # re-plans the closed loop sent (iprompt_closed)
    outcome: str = ''
    reason: str = ''
    perception: str = 'truth'       # what the planner was told (--perception)
    #: The swept parameters' values of the pick's configuration (--sweep), by name; a column each.
    swept: dict = field(default_factory=dict)

    def csv_row(self) -> dict[str, str]:
        out = {}
        values = asdict(self)
        values.update(values.pop('swept'))
        for name, value in values.items():
            if isinstance(value, bool):
                value = 'true' if value else 'false'
            elif isinstance(value, float):
                # no 5.6e-17 noise
                value = '' if math.isnan(value) else f'{round(value, 9) + 0.0:.6g}'
            out[name] = value
        return out


# -- reports --------------------------------------------------------------------------------------
def judge(row: PickRow, knock_tolerance: float = KNOCK_TOLERANCE) -> PickRow:
    """Set ``clean`` (evaluation.PickEvaluation's definition) and, when it is not, why."""
    displacement = row.target_displacement_m
    row.cycle_s = cycle_time(row.plan_time_s, row.execution_s)
    row.clean = _evaluation.clean_pick(
        row.success, row.others_inside, displacement, knock_tolerance
    )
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


def row_from_reports(spec: PickSpec, mode: str, pick_report, plan_report=None,
                     replans: int = 0) -> PickRow:
    """Return a row from the simulation's pick report and the planner's plan report.

    ``replans``: the closed loop's re-plans of the pick (plan reports with ``replan`` > 0).
    """
    from iprompt_ros.ros.reports import detection_fruit_ids, neighbour_contact, pushed_fruits

    target = pick_report.target_id or spec.target
    row = PickRow(scene=spec.scene, target=target, mode=mode, success=bool(pick_report.success),
                  contact=neighbour_contact(pick_report),
                  target_displacement_m=float(pick_report.target_displacement),
                  target_max_displacement_m=float(pick_report.target_max_displacement),
                  execution_s=float(pick_report.execution_time),
                  others_inside=' '.join(pick_report.others_inside), outcome=pick_report.outcome,
                  replans=replans)
    if plan_report is not None:
        row.plan_time_s = float(plan_report.plan_time)
        names = detection_fruit_ids(pick_report)
        row.pushes = ' '.join(f'{fruit or detection}:{direction[:-1]}'
                              for detection, fruit, direction in pushed_fruits(plan_report, names))
    judge(row)
    if target != spec.target:
        row.reason = '; '.join(
            filter(None, [row.reason, f'went for {target}, expected {spec.target}'])
        )
    return row


def row_from_evaluation(spec: PickSpec, evaluation) -> PickRow:
    """Return a row from an in-process pick, or from a pick that could not be planned or run.

    The first is a :class:`~iprompt_ros.evaluation.PickEvaluation`, the second a
    :class:`~iprompt_ros.evaluation.PickNotRun`.
    """
    if not evaluation.ran:
        mode, reason = evaluation.mode, evaluation.reason
        outcome = 'not_pickable' if reason.startswith('NotPickableError') else 'refused'
        return PickRow(
            scene=spec.scene, target=spec.target, mode=mode, outcome=outcome, reason=reason
        )
    result = evaluation.result
    row = PickRow(
        scene=spec.scene,
        target=spec.target,
        mode=evaluation.mode,
        success=result.success,
        contact=evaluation.contact,
        target_displacement_m=result.target_displacement,
        target_max_displacement_m=result.target_max_displacement,
        plan_time_s=evaluation.plan_time_s,
        execution_s=evaluation.execution_s,
        others_inside=' '.join(result.others_inside),
        outcome=result.outcome,
        pushes=' '.join(evaluation.push_labels),
        replans=evaluation.replans,
    )
    return judge(row)


# -- statistics and tables ------------------------------------------------------------------------
def _rate(flags: list[bool]) -> str:
    return f'{100.0 * sum(flags) / len(flags):.1f} % ({sum(flags)}/{len(flags)})' if flags else '-'


def _stat(
    values: list[float], how: Callable[[np.ndarray], float], scale: float, digits: int
) -> str:
    finite = np.array([v for v in values if math.isfinite(v)], dtype=float)
    return f'{how(finite) * scale:.{digits}f}' if finite.size else '-'


def _number(value: float) -> str:
    return f'{value:.0f}' if math.isfinite(value) else '-'


def summary_table(rows: Sequence[PickRow], modes: Sequence[str]) -> str:
    """Return the per-mode Markdown table of results.md."""
    lines = [
        '| mode | picks | success | clean | contact | target displacement mean (mm) | max (mm) | '
        'plan time p50 (ms) | p99 (ms) | execution mean (s) | cycle mean (s) | picks per hour |',
        '|---|---|---|---|---|---|---|---|---|---|---|---|',
    ]
    for mode in modes:
        mine = [r for r in rows if r.mode == mode]
        displacement = [r.target_displacement_m for r in mine]
        plan = [r.plan_time_s for r in mine]
        lines.append(
            ' | '.join(
                [
                    f'| {mode}',
                    str(len(mine)),
                    _rate([r.success for r in mine]),
                    _rate([r.clean for r in mine]),
                    _rate([r.contact for r in mine]),
                    _stat(displacement, np.mean, 1e3, 1),
                    _stat(displacement, np.max, 1e3, 1),
                    _stat(plan, lambda a: np.percentile(a, 50), 1e3, 2),
                    _stat(plan, lambda a: np.percentile(a, 99), 1e3, 2),
                    _stat([r.execution_s for r in mine], np.mean, 1.0, 2),
                    _stat([r.cycle_s for r in mine], np.mean, 1.0, 2),
                    _number(picks_per_hour([r.cycle_s for r in mine], [r.success for r in mine])),
                ]
            )
            + ' |'
        )
    return '\n'.join(lines)


def kind_table(rows: Sequence[PickRow], modes: Sequence[str]) -> str:
    """Clean rate per kind of cluster and mode, and what pushing buys against not pushing.

    Rows without a kind (bundled scenes, ``--random`` clusters) are left out. ``rescued``: of the
    picks where ``no_push`` is not clean, how many ``iprompt`` picks cleanly; ``spoiled``: of those
    where ``no_push`` is clean, how many ``iprompt`` does not.
    """
    groups = _kind_groups(rows, modes)
    if not groups:
        return ''
    compare = 'iprompt' in modes and 'no_push' in modes
    header = '| kind | clusters | ' + ' | '.join(f'{m} clean' for m in modes)
    header += ' | rescued | spoiled |' if compare else ' |'
    lines = [header, '|---|---|' + '---|' * (len(modes) + 2 * compare)]
    for label, picks, cells in groups:
        lines.append(f'| {label} | {picks} | ' + ' | '.join(_rate(c) for c in cells) + ' |')
    return '\n'.join(lines)


def _kind_groups(rows: Sequence[PickRow], modes: Sequence[str]) -> list[tuple[str, int, list]]:
    """Return per kind, and for all occluded kinds, (label, picks, flags).

    ``flags``: a list of clean flags per mode, then the rescued and the spoiled flags when both
    iprompt and no_push ran.
    """
    kinds = [k for k in dict.fromkeys(r.kind for r in rows) if k]
    if not kinds:
        return []
    compare = 'iprompt' in modes and 'no_push' in modes
    out = []
    groups = [(k, [k]) for k in kinds] + [('all occluded', [k for k in kinds if k != 'control'])]
    for label, members in groups:
        mine = [r for r in rows if r.kind in members]
        by = {(r.scene, r.target, r.mode): r for r in mine}
        picks = list(dict.fromkeys((r.scene, r.target) for r in mine))
        cells = [[by[(*p, m)].clean for p in picks if (*p, m) in by] for m in modes]
        if compare:
            both = [p for p in picks if (*p, 'iprompt') in by and (*p, 'no_push') in by]
            failing = [p for p in both if not by[(*p, 'no_push')].clean]
            cleaned = [p for p in both if by[(*p, 'no_push')].clean]
            cells += [[by[(*p, 'iprompt')].clean for p in failing],
                      [not by[(*p, 'iprompt')].clean for p in cleaned]]
        out.append((label, len(picks), cells))
    return out


def configuration_label(configuration: Sequence[tuple[str, object]]) -> str:
    """``name=value name=value`` of a sweep's configuration."""
    return ' '.join(f'{name}={value}' for name, value in configuration)


def sweep_table(rows: Sequence[PickRow], modes: Sequence[str]) -> str:
    """Return a sweep's table: a row per configuration and kind of cluster.

    Scenes without a kind get a row per configuration; a column per swept parameter; clean rates
    beside no pushing.
    """
    names = swept_names(rows)
    compare = 'iprompt' in modes and 'no_push' in modes
    header = ('| ' + ' | '.join(names) + ' | kind | picks | '
              + ' | '.join(f'{m} clean' for m in modes))
    header += ' | rescued | spoiled |' if compare else ' |'
    lines = [header, '|' + '---|' * (len(names) + 2 + len(modes) + 2 * compare)]
    for configuration in configurations(rows):
        mine = [r for r in rows if tuple(r.swept.items()) == configuration]
        values = ' | '.join(str(v) for _, v in configuration)
        groups = _kind_groups(mine, modes)
        if not groups:
            picks = len({(r.scene, r.target) for r in mine})
            cells = [[r.clean for r in mine if r.mode == m] for m in modes]
            groups = [('(scenes)', picks, cells + [[], []] * compare)]
        for label, picks, cells in groups:
            rates = ' | '.join(_rate(c) for c in cells)
            lines.append(f'| {values} | {label} | {picks} | {rates} |')
    return '\n'.join(lines)


def best_configuration(rows: Sequence[PickRow], mode: str = 'iprompt',
                       current: Sequence[tuple[str, object]] = ()) -> tuple[tuple, int, int]:
    """Return the sweep's best configuration, and its clean and spoiled counts.

    The best has the most clean ``mode`` picks of occluded clusters (of all picks when no row has
    a kind); fewer spoiled picks break a tie, and then the ``current`` values (the parameters'
    values without the sweep): a change that buys nothing is not made.
    """
    scored = []
    for configuration in configurations(rows):
        mine = [r for r in rows if tuple(r.swept.items()) == configuration]
        groups = {label: cells for label, _, cells in _kind_groups(mine, ['iprompt', 'no_push'])}
        if 'all occluded' in groups:
            clean = sum(groups['all occluded'][0] if mode == 'iprompt' else
                        groups['all occluded'][1])
            spoiled = sum(groups['all occluded'][3])
        else:
            clean, spoiled = sum(r.clean for r in mine if r.mode == mode), 0
        scored.append((clean, -spoiled, same_configuration(configuration, current), configuration))
    clean, spoiled, _, configuration = max(scored, key=lambda s: s[:3])
    return configuration, clean, -spoiled


def same_configuration(configuration: Sequence[tuple[str, object]],
                       current: Sequence[tuple[str, object]]) -> bool:
    """Return whether ``configuration`` holds the ``current`` values (0 and 0.0 alike)."""
    # 0 and 0.0 alike: results.csv gives back an integer for a float swept as 0.0
    values = dict(current)
    return bool(values) and all(
        name in values and (value == values[name] or (isinstance(value, float) and isinstance(
            values[name], (int, float)) and math.isclose(value, values[name])))
        for name, value in configuration)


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
        lines.append(
            f'| {scene} | {target} | ' + ' | '.join(_cell(by_mode.get(m)) for m in modes) + ' |'
        )
    return '\n'.join(lines)


def perceptions(rows: Sequence[PickRow]) -> list[str]:
    """Return the perceptions ``rows`` were planned on, in their order."""
    return list(dict.fromkeys(r.perception for r in rows))


def markdown(rows: Sequence[PickRow], modes: Sequence[str], bundled: Sequence[str], command: str,
             wall_s: float, notes: Sequence[str] = (),
             current: Sequence[tuple[str, object]] = ()) -> str:
    """Return results.md: the tables of every perception the picks were planned on, in turn.

    ``current``: the swept parameters' values without the sweep, which a tie keeps.
    """
    told = perceptions(rows)
    picks = len({(r.scene, r.target) for r in rows})
    random_scenes = sorted({r.scene for r in rows} - set(bundled))
    parts = [
        '# I-ProMP evaluation',
        '',
        f'`{command}`, {time.strftime("%Y-%m-%d %H:%M")}: '
        f'{picks} pick(s) per mode ({len(bundled)} scene(s) of '
        f'--scenes, {len(random_scenes)} random cluster(s))'
        + (f', planned on each of {", ".join(told)}' if len(told) > 1 else '')
        + f', {len(rows)} in all, wall time {wall_s:.0f} s. How to read it: docs/evaluation.md.',
        '',
        *[f'{note}\n' for note in notes],
    ]
    for perception in told:
        mine = [r for r in rows if r.perception == perception]
        level = '##'
        if len(told) > 1:
            parts += [f'## Planned on {perception} (--perception)', '']
            level = '###'
        if swept_names(mine):
            parts += _sweep_sections(mine, modes, level, current)
        else:
            parts += _sections(mine, modes, bundled, random_scenes, level)
    failed = [r for r in rows if r.outcome in HARNESS_FAILURES]
    if failed:
        parts += ['## Picks the harness could not complete', '']
        parts += [
            f'- {r.scene} / {r.target} / {r.mode} / {r.perception}: {r.outcome}: {r.reason}'
            for r in failed
        ] + ['']
    return '\n'.join(parts)


def _sections(rows: Sequence[PickRow], modes: Sequence[str], bundled: Sequence[str],
              random_scenes: Sequence[str], level: str) -> list[str]:
    parts = [f'{level} All picks', '', summary_table(rows, modes), '']
    by_kind = kind_table(rows, modes)
    if by_kind:
        parts += [f'{level} Per kind of generated cluster (--clusters)', '', by_kind, '']
    groups = [('Bundled occluded scenes (' + ', '.join(s for s in OCCLUDED if s in bundled) + ')',
               [r for r in rows if r.scene in OCCLUDED and r.scene in bundled]),
              ('Scenes of --scenes', [r for r in rows if r.scene in bundled]),
              ('Random clusters (--random)', [r for r in rows if r.scene in random_scenes])]
    shown = [list(rows)]
    for title, subset in groups:
        if subset and not any(
            len(subset) == len(other) and all(a is b for a, b in zip(subset, other))
            for other in shown
        ):
            shown.append(subset)
            parts += [f'{level} {title}', '', summary_table(subset, modes), '']
    if bundled:
        parts += [f'{level} Scenes of --scenes, pick by pick', '',
                  scene_table(rows, modes, bundled), '']
    return parts


def swept_names(rows: Sequence[PickRow]) -> list[str]:
    """Return the parameters ``rows`` were swept over (--sweep), in their order."""
    return list(dict.fromkeys(name for r in rows for name in r.swept))


def configurations(rows: Sequence[PickRow]) -> list[tuple]:
    """Return the configurations of a sweep, in their order: tuples of (name, value) pairs."""
    return list(dict.fromkeys(tuple(r.swept.items()) for r in rows))


def _sweep_sections(rows: Sequence[PickRow], modes: Sequence[str], level: str,
                    current: Sequence[tuple[str, object]] = ()) -> list[str]:
    best, clean, spoiled = best_configuration(rows, current=current)
    kept = ', the current values' if same_configuration(best, current) else ''
    parts = [f'{level} Sweep (--sweep): a row per configuration and kind', '',
             sweep_table(rows, modes), '',
             f'Most clean I-ProMP picks of occluded clusters: {configuration_label(best)} '
             f'({clean} clean, {spoiled} spoiled{kept}). Chosen on these clusters, it says '
             'nothing of others: evaluate it once on the held-out split.', '']
    for configuration in configurations(rows):
        mine = [r for r in rows if tuple(r.swept.items()) == configuration]
        parts += [f'{level}# {configuration_label(configuration)}', '',
                  summary_table(mine, modes), '']
    return parts


def write_csv(rows: Sequence[PickRow], path: Path) -> None:
    """Write results.csv: :data:`CSV_FIELDS`, then a column per swept parameter."""
    with path.open('w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=list(CSV_FIELDS) + swept_names(rows))
        writer.writeheader()
        for row in rows:
            writer.writerow(row.csv_row())


def read_csv(path: Path) -> list[PickRow]:
    """results.csv back into rows (for comparing runs)."""
    import yaml

    types = {f.name: f.type for f in fields(PickRow)}
    rows = []
    with path.open(newline='') as stream:
        for record in csv.DictReader(stream):
            values: dict = {'swept': {}}
            for name, text in record.items():
                kind = types.get(name)
                if kind in ('bool', bool):
                    values[name] = text == 'true'
                elif kind in ('float', float):
                    values[name] = math.nan if text == '' else float(text)
                elif kind in ('int', int):
                    values[name] = int(text)
                elif kind is not None:
                    values[name] = text
                else:                           # a swept parameter's column
                    values['swept'][name] = yaml.safe_load(text)
            rows.append(PickRow(**values))
    return rows
