"""``iprompt-report BAG [--plots DIR [--format pdf|svg|png]] [--json]``: Table I and Fig. 7.

The picks are those of a recorded run.

Table
-----
From the recorded ``harvester_sim_node/pick_report`` of each pick: its scene, whether the target
was picked, and for the target and every neighbour that was pushed or reached, Table I's minimum
and maximum horizontal distance between the gripper and the fruit while the gripper was at the
fruit's altitude, and the contact flag (0 < d_min <= r_f_max + r_g_max). A neighbour's push (v1 =
along the row, v2 = across it, and its sign) comes from the plan report of the executed plan (the
last plan made before the pick started, see :func:`iprompt_ros.analysis.picks.picks`), which also
gives the plan time; the execution time is the pick's ``duration_s``. ``-``: not in the bag.
Printed as one Markdown table (``--json``: the same data, exact).

Plots (``--plots DIR``, one figure per pick, like the paper's Fig. 7 d-i)
----------------------------------------------------------------------
At the paper's two-column width (7.16 in), as vector PDF (default) or SVG, or PNG at 300 dpi
(``--format``). (a)-(c) the planned I-ProMP: mean path, +-2 sigma tube to scale, via-points,
pushed poses and their stems, with the fruits the plan was made on; from the recorded
``planned_path`` markers of the executed plan, else re-planned from the recorded detections;
(d)-(f) the executed gripper path (forward kinematics of the recorded ``joint_states``) and every
fruit's path (the recorded ground-truth detections), in the same limits; each as side (x-z),
front (y-z) and top (x-y) views in the arm base frame, zoomed on the cluster; (g)-(h) the joint
tracking error over the pick (the FollowJointTrajectory feedback's ``error``, else the executed
trajectory minus ``joint_states``). Drawn by :mod:`iprompt_ros.analysis.figures`. A two-arm bag:
one figure per pick of each arm (``<arm>_pick_<n>_...``), in that arm's base frame, its mount
from config/arms.yaml.

Errors (a missing, empty, truncated or non-MCAP file, not a ROS 2 bag, no pick reports) are one
line on stderr and exit status 2.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from iprompt_ros.analysis.arms import (PassFigures, RobotPass, RobotRecording, bag_arms,
                                       load_robot, pass_figures, robot_passes)
from iprompt_ros.analysis.figures import plot_pick
from iprompt_ros.analysis.picks import Pick, picks
from iprompt_ros.analysis.regression import ReplanSettings
from iprompt_ros.bag import BagError
from iprompt_ros.cli import run_command
from iprompt_ros.cli.arguments import ArgumentParser
from iprompt_ros.errors import IPrompError, printable
from iprompt_ros.ros.decoding import ReplayError, damage_warnings, load_recording, open_bag
from iprompt_ros.ros.reports import FRUIT_ROLES, message_dict
from iprompt_ros.sim.metrics import picks_per_hour

PROG = 'iprompt-report'
TABLE_ROLES = ('pick_report', 'plan_report', 'ripe', 'unripe')
PLOT_ROLES = TABLE_ROLES + ('path', 'trajectory', 'joint_states', 'feedback')

HEADER = (
    '| pick | scene | target | picked | fruit | role | pushed | at its altitude | d_min cm | '
    'd_max cm | contact | plan ms | execution s | cycle s |'
)
RULE = '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|'
#: The table of a two-arm bag: the arm (its namespace) after the pick's number.
ARM_HEADER = HEADER.replace('| pick |', '| pick | arm |', 1)
ARM_RULE = RULE + '---|'


# --------------------------------------------------------------------------------------------
# table

def _cm(value: float) -> str:
    return '-' if not math.isfinite(value) else f'{value * 100:.2f}'


def _fixed(value: float, scale: float = 1.0) -> str:
    return '-' if not math.isfinite(value) else f'{value * scale:.2f}'


def fruit_rows(pick: Pick) -> list[dict[str, Any]]:
    """Return the target, then each neighbour pushed or reached, with its push (``v1+`` or '')."""
    pushed = {p.fruit_id: p.direction for p in pick.pushes if p.fruit_id is not None}
    rows = []
    ordered = sorted(pick.fruits, key=lambda f: FRUIT_ROLES[f.role] != 'target')
    for fruit in ordered:
        role = FRUIT_ROLES[fruit.role]
        if role != 'target' and not (fruit.reached or fruit.fruit_id in pushed):
            continue
        rows.append(
            {
                'fruit': fruit.fruit_id,
                'role': role,
                'pushed': pushed.get(fruit.fruit_id, ''),
                'reached': fruit.reached,
                'd_min': fruit.d_min,
                'd_max': fruit.d_max,
                'contact': fruit.contact,
                'max_displacement_m': fruit.max_displacement,
                'values': message_dict(fruit),
            }
        )
    for push in pick.pushes:                       # pushes the bag cannot name by fruit id
        if push.fruit_id is None:
            rows.append(
                {
                    'fruit': f'{push.detection_id} (detection)',
                    'role': 'neighbour',
                    'pushed': push.direction,
                    'reached': None,
                    'd_min': math.nan,
                    'd_max': math.nan,
                    'contact': None,
                    'max_displacement_m': math.nan,
                    'values': {},
                }
            )
    return rows


def _flag(value: bool | None) -> str:
    return '-' if value is None else ('yes' if value else 'no')


def cycle_of(pick: Pick) -> float:
    """Return the pick's cycle time from its recorded reports: plan time + execution to the cut.

    It is :func:`iprompt_ros.sim.metrics.cycle_time`'s; NaN when the bag lacks the plan report.
    """
    return pick.cycle_s


def table(found: Sequence[Pick], arms: bool = False) -> str:
    """Table I of every pick as Markdown: one row per fruit, the pick's figures on its first row.

    With ``arms``, a column names the arm that picked (:data:`ARM_HEADER`).
    """
    lines = [ARM_HEADER, ARM_RULE] if arms else [HEADER, RULE]
    for pick in found:
        picked = 'yes' if pick.success else f'NO ({pick.outcome or "?"})'
        plan_ms = _fixed(pick.plan.plan_time_s, 1e3) if pick.plan is not None else '-'
        for k, row in enumerate(fruit_rows(pick)):
            first = k == 0
            lines.append(
                '| '
                + ' | '.join(
                    [
                        str(pick.number),
                        *([pick.arm] if arms else []),
                        (pick.scene or '-') if first else '',
                        pick.target if first else '',
                        picked if first else '',
                        row['fruit'],
                        row['role'],
                        row['pushed'] or '-',
                        _flag(row['reached']),
                        _cm(row['d_min']),
                        _cm(row['d_max']),
                        _flag(row['contact']),
                        plan_ms if first else '',
                        _fixed(pick.duration_s) if first else '',
                        _fixed(cycle_of(pick)) if first else '',
                    ]
                )
                + ' |'
            )
    # ids, scenes and outcomes are the bag's: a newline in one would forge a row
    return '\n'.join(printable(line) for line in lines)


def summary(found: Sequence[Pick]) -> str:
    picked = sum(p.success for p in found)
    plan_ms = [
        p.plan.plan_time_s * 1e3
        for p in found
        if p.plan is not None and math.isfinite(p.plan.plan_time_s)
    ]
    execution = [p.duration_s for p in found if math.isfinite(p.duration_s)]
    parts = [f'{picked} of {len(found)} pick(s) succeeded']
    if plan_ms:
        parts.append(f'plan time mean {np.mean(plan_ms):.2f} ms')
    if execution:
        parts.append(f'execution mean {np.mean(execution):.2f} s')
    cycles = [cycle_of(p) for p in found]
    if any(math.isfinite(c) for c in cycles):
        hourly = picks_per_hour(cycles, [p.success for p in found])
        parts.append(f'cycle mean {np.nanmean(cycles):.2f} s, {hourly:.0f} picks per hour')
    missing = sum(p.plan is None for p in found)
    if missing:
        parts.append(f'{missing} pick(s) without their plan report in the bag')
    return '; '.join(parts)


def _finite(value: Any) -> Any:
    """Map NaN and infinities to None (JSON has neither), through dicts and lists."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return None if isinstance(value, float) and not math.isfinite(value) else value


def as_json(found: Sequence[Pick]) -> list[dict[str, Any]]:
    """Every pick: the recorded report's fields (``report``) and the figures the table shows."""
    def number(value: float) -> float | None:
        return value if math.isfinite(value) else None

    data = []
    for pick in found:
        plan = pick.plan
        data.append(
            {
                'pick': pick.number,
                **({'arm': pick.arm} if pick.arm else {}),
                'scene': pick.scene,
                'target': pick.target,
                'success': pick.success,
                'outcome': pick.outcome,
                'start_time': number(pick.start_time),
                'execution_s': number(pick.duration_s),
                'cycle_s': number(cycle_of(pick)),
                'report': _finite(message_dict(pick.report)),
                'plan': None
                if plan is None
                else {
                    'number': plan.number,
                    'stamp_ns': plan.stamp_ns,
                    'scene': plan.report.scene,
                    'target_detection': plan.target,
                    'plan_time_s': number(plan.plan_time_s),
                    'plan_time_ms': number(plan.plan_time_s * 1e3),
                    'pushes': [
                        {
                            'detection': p.detection_id,
                            'fruit': p.fruit_id,
                            'direction': p.direction,
                        }
                        for p in pick.pushes
                    ],
                },
                'fruits': [_finite(row) for row in fruit_rows(pick)],
            }
        )
    return data


# --------------------------------------------------------------------------------------------
# two arms

ARM_FIGURES_HEADER = ('| arm | picks | cut | clean | cycle p50 s | picks per hour |\n'
                      '|---|---|---|---|---|---|')


def _hourly(value: float) -> str:
    return '-' if not math.isfinite(value) else f'{value:.0f}'


def _fruits(found: dict[str, list[str]]) -> str:
    return ', '.join(f'{reason} {len(fruits)} ({", ".join(fruits)})'
                     for reason, fruits in found.items()) or 'none'


def pass_text(figures: PassFigures) -> str:
    """Return a pass's figures as Markdown: per arm, the robot, the allocator's decisions.

    An arm's picks per hour are of its summed cycle times (as the single arm's summary); the
    robot's of its span, its arms working at once.
    """
    lines = [ARM_FIGURES_HEADER]
    for arm in figures.arms:
        lines.append(f'| {arm.arm} | {arm.picks} | {arm.cut} | {arm.clean} | '
                     f'{_fixed(arm.cycle_p50_s)} | {_hourly(arm.picks_per_hour)} |')
    robot = figures.robot
    lines.append(f'| robot | {robot.picks} | {robot.cut} | {robot.clean} | '
                 f'{_fixed(robot.cycle_p50_s)} | {_hourly(robot.picks_per_hour)} |')
    lines.append(f'robot: {robot.cut} fruit(s) cut in {_fixed(robot.span_s)} s of simulated time '
                 f"(the first pick's start to the last pick's end): "
                 f'{_hourly(robot.picks_per_hour)} picks per hour; '
                 f'{figures.home_moves} move(s) home (not picks)')
    allocation = figures.allocation
    if allocation is None:
        lines.append('allocator: no decisions in the bag')
        return '\n'.join(printable(line) for line in lines)
    given = ', '.join(f'{arm} {n}' for arm, n in allocation.assignments.items())
    lines.append(
        f'allocator: {allocation.messages} decision message(s); assigned {given}; '
        f'{allocation.retries} retry(ies); held back: {_fruits(allocation.held)}; '
        f'left unpicked: {_fruits(allocation.left)}; '
        f'assigned twice: {", ".join(allocation.assigned_twice) or "none"}; '
        f'{"finished" if allocation.finished else "not finished"}')
    return '\n'.join(printable(line) for line in lines)


def robot_json(arms: Sequence[str], passes: Sequence[RobotPass],
               figures: Sequence[PassFigures]) -> dict[str, Any]:
    """Return the report of a two-arm bag: its arms, and per pass its figures and picks."""
    return {
        'arms': list(arms),
        'passes': [
            {**_finite(dataclasses.asdict(f)), 'picks': as_json(p.picks)}
            for p, f in zip(passes, figures)
        ],
    }


def report_robot(recording: RobotRecording, as_data: bool) -> None:
    """Print the report of a two-arm bag: per pass, Table I with the arm and the figures."""
    passes, notes = robot_passes(recording)
    for note in notes:
        print(printable(f'{PROG}: warning: {note}'), file=sys.stderr)
    found = [pick for p in passes for pick in p.picks]
    if not found:
        raise ReplayError(f'{recording.info.directory}: its pick reports hold no pick (only '
                          'moves home)')
    figures = [pass_figures(recording.arms, p) for p in passes]
    if as_data:
        json.dump(robot_json(recording.arms, passes, figures), sys.stdout, indent=1)
        sys.stdout.write('\n')
        return
    print(printable(f'{recording.info.directory}: {len(recording.arms)} arm(s) '
                    f'({", ".join(recording.arms)}), {len(found)} pick(s) in {len(passes)} '
                    'pass(es)'))
    for robot_pass, pass_figures_ in zip(passes, figures):
        print(f'\n## pass {robot_pass.number} of {len(passes)}\n')
        if robot_pass.picks:
            print(table(robot_pass.picks, arms=True))
            print(f'\n{printable(summary(robot_pass.picks))}\n')
        else:
            print('no pick\n')
        print(pass_text(pass_figures_))


def _safe(text: str) -> str:
    return ''.join(c if c.isalnum() or c in '-_' else '_' for c in text) or 'pick'


# ---------------------------------------------------------------------------------------------
# main

def arm_settings_of(arms: Sequence[str], params_file: Path | None
                    ) -> dict[str, ReplanSettings]:
    """Each arm's planner settings, by name, as the launch file and the demo give them.

    Its joints, elbow branch and limits, and the robot frame's pose in its base frame (the arm's
    detections are in the robot frame): the mounts of ``config/arms.yaml``.
    """
    from iprompt_ros.config.arms import robot_arms
    from iprompt_ros.config.params import RobotArmsParams

    robot = RobotArmsParams.default()
    base = ReplanSettings.load(params_file).params
    known = {a.name: a for a in robot_arms(dataclasses.replace(robot.arms, count=2), base)}
    missing = [arm for arm in arms if arm not in known]
    if missing:
        raise ReplayError(f'--plots: arm(s) {", ".join(missing)} of the bag are not among '
                          f'config/arms.yaml\'s arms.names {list(known)}: no mount known')
    return {arm: ReplanSettings.load(params_file, known[arm].planner_overrides(robot.robot_frame))
            for arm in arms}


#: --format's choices, the default first.
IMAGE_FORMATS = ('pdf', 'svg', 'png')


def plot_picks(recording: Any, found: Sequence[Pick], settings: ReplanSettings, directory: Path,
               prefix: str, quiet: bool, image_format: str = 'pdf') -> None:
    """Write one figure per pick of ``found`` into ``directory``: ``<prefix>pick_<n>_<target>``.

    Says each file written (on stderr when ``quiet``: the JSON owns stdout).
    """
    try:
        import matplotlib  # noqa: F401 - only to say clearly that it is missing
    except ImportError:
        raise ReplayError('--plots needs matplotlib (pip install matplotlib)') from None
    for pick in found:
        written = plot_pick(recording, pick, settings,
                            directory / f'{prefix}pick_{pick.number:02d}_{_safe(pick.target)}'
                            f'.{image_format}')
        print(f'wrote {written}', file=sys.stderr if quiet else sys.stdout)


def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(
        prog=PROG,
        description=__doc__.splitlines()[0],
        epilog='Exit status: 0 done, 2 bad input (a damaged bag too, without --allow-damaged).',
    )
    parser.add_argument('bag', help='bag directory or .mcap file')
    parser.add_argument(
        '--plots', type=Path, metavar='DIR', help='write one figure per pick into DIR'
    )
    parser.add_argument(
        '--format', choices=IMAGE_FORMATS, default=IMAGE_FORMATS[0],
        help='--plots: pdf (default) or svg, vector at paper size; png at 300 dpi')
    parser.add_argument(
        '--json', action='store_true', help='print the picks as JSON instead of the table'
    )
    parser.add_argument('--params', help='planner parameter file for the kinematics and re-plans '
                        '(default: the bundled config/planner.yaml)')
    parser.add_argument(
        '--allow-damaged',
        action='store_true',
        help='report on the intact part of a damaged bag (what was lost is printed)',
    )
    args = parser.parse_args(argv)

    def work() -> None:
        settings = ReplanSettings.load(args.params)
        info = open_bag(args.bag, allow_damaged=args.allow_damaged)
        for warning in damage_warnings(info):
            print(printable(f'{PROG}: warning: {warning}'), file=sys.stderr)
        if bag_arms(info):
            robot = load_robot(args.bag, PLOT_ROLES if args.plots else TABLE_ROLES, info)
            for warning in robot.warnings:
                print(printable(f'{PROG}: warning: {warning}'), file=sys.stderr)
            report_robot(robot, args.json)
            if args.plots:
                for arm, arm_settings in arm_settings_of(robot.arms, args.params).items():
                    recording = robot.recordings[arm]
                    plot_picks(recording, picks(recording), arm_settings, args.plots,
                               f'{arm}_', args.json, args.format)
            return
        recording = load_recording(args.bag, PLOT_ROLES if args.plots else TABLE_ROLES, info)
        for warning in recording.warnings:
            print(printable(f'{PROG}: warning: {warning}'), file=sys.stderr)
        recording.require('pick_report', purpose='the report')
        found = picks(recording)
        if not found:
            raise ReplayError(f'{info.directory}: its pick reports hold no pick')
        if args.json:
            json.dump(as_json(found), sys.stdout, indent=1)
            sys.stdout.write('\n')
        else:
            print(f'{info.directory}: {len(found)} pick(s)\n')
            print(table(found))
            print(f'\n{printable(summary(found))}')
        if args.plots:
            plot_picks(recording, found, settings, args.plots, '', args.json, args.format)
    return run_command(PROG, args.bag, work, (ReplayError, BagError, IPrompError))


if __name__ == '__main__':
    sys.exit(main())
