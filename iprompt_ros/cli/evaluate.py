"""``iprompt-evaluate``: I-ProMP against no pushing and a vertical approach, pick by pick.

Every pick runs over ROS.

For every mode (``iprompt``: the planner with SIP's pushes; ``no_push``: the planner with pushing
off, its ProMPs conditioned only at p_bs and the target; ``vertical``: a straight approach from
below, sent by this tool as a FollowJointTrajectory goal, no planner) the tool starts
``harvester_sim_node`` (headless, as fast as it can), ``planner_node`` (on the simulation's clock;
not for ``vertical``) and ``run_recorder_node`` (one bag per mode) as processes, and picks every
ripe fruit of the chosen scenes: the bundled ones and ``--random`` seeded random clusters (written
as scene files into the output directory and loaded by path).

Every pick starts from home in a freshly reset scene; in a scene with several ripe fruits the k-th
pick's scene lacks the k - 1 ripe fruits nearer home (as the harvester would find it after picking
them), so every target is tried in every mode whatever became of the others. Per pick the
simulation's ``~/pick_report`` gives the outcome and Table I, the planner's ``~/plan_report`` the
plan time and the pushes. A node that dies or a pick that times out is a failed pick with its
reason; the nodes are restarted and the run goes on.

Writes ``results.csv`` (a row per pick) and ``results.md`` (per mode: success, clean and contact
rates, target displacement, plan and execution times; docs/evaluation.md explains them),
``bags/<mode>/``, ``logs/<mode>/`` and ``scenes/`` under ``--output``.

Exit status: 0 when every pick ran (whatever its outcome), 3 when some could not be run (timeout, a
node died), 2 on bad input (a setup failure: one line says why), 130 when interrupted (the picks
done so far are written).
ROS_DOMAIN_ID comes from the environment (default 0); with ``--jobs N`` the modes run N at a time,
each on its own domain (ROS_DOMAIN_ID, ROS_DOMAIN_ID + 1, ...).

This module is the command line: it parses the options and calls the library,
:mod:`iprompt_ros.evaluation`.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import sys
import time
from pathlib import Path
from typing import Sequence


def _import_quietly(module: str):
    """Import ``module`` with file descriptor 2 on /dev/null.

    pybullet prints its build time there from C.
    """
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
MODES = _evaluation.MODES

# The library (iprompt_ros.evaluation), imported quietly above: this module is its command line.
from iprompt_ros.cli.arguments import (MAX_WAIT_S, ArgumentParser, bounded_int,  # noqa: E402
                                       finite_float)
from iprompt_ros.evaluation.picks import SetupError, load_scenes, pick_specs  # noqa: E402
from iprompt_ros.evaluation.results import (HARNESS_FAILURES, OCCLUDED,  # noqa: E402
                                            best_configuration, configuration_label, kind_table,
                                            markdown, perceptions, same_configuration,
                                            summary_table, sweep_table, swept_names, write_csv)
from iprompt_ros.evaluation.engines import ENGINES, RETRIES  # noqa: E402
from iprompt_ros.evaluation.journal import JOURNAL, write_run_file  # noqa: E402
from iprompt_ros.evaluation.runs import run, run_in_process  # noqa: E402

QUICK_RANDOM = 2
#: Largest ROS_DOMAIN_ID Fast DDS accepts (UDP ports 7400 + 250 * domain).
MAX_DOMAIN = 232
#: Most random or generated clusters one run takes: a pick per mode each, some days of picking.
MAX_CLUSTERS = 100_000
#: Largest --seed: numpy's classic seed range (a seed names its scene file, random_<seed>.yaml).
MAX_SEED = 2**32 - 1
#: Most worker processes --in-process starts.
MAX_WORKERS = 64


def _list(text: str) -> list[str]:
    return [item.strip() for item in text.split(',') if item.strip()]


def _clusters(text: str) -> tuple[str, int, int]:
    """``--clusters SPLIT:N[:START]`` as (split, count, start), N and START read as --random is."""
    from iprompt_ros.planning.clusters import SPLITS

    parts = text.split(':')
    if len(parts) not in (2, 3) or parts[0] not in SPLITS:
        raise argparse.ArgumentTypeError(
            f'{text!r}: give SPLIT:N or SPLIT:N:START with SPLIT one of {", ".join(SPLITS)}')
    count = bounded_int(0, MAX_CLUSTERS)(parts[1])
    start = bounded_int(0, MAX_SEED)(parts[2]) if len(parts) == 3 else 0
    # the splits are ranges of one seed line: tuning's end is held_out's start, and a tuning run
    # past it would tune on held-out clusters
    ends = sorted(b for b in SPLITS.values() if b > SPLITS[parts[0]])
    if ends and SPLITS[parts[0]] + start + count > ends[0]:
        raise argparse.ArgumentTypeError(
            f'{text!r}: START + N must be <= {ends[0] - SPLITS[parts[0]]} (the {parts[0]} split '
            'ends there)')
    return parts[0], count, start


def parse_arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    """Return the options of ``argv``, checked; a bad one exits 2 with one line on stderr."""
    from iprompt_ros.config.resources import scene_paths
    from iprompt_ros.planning.clusters import SPLITS

    parser = ArgumentParser(
        prog='iprompt-evaluate',
        description=__doc__.split('\n\n')[0].strip('`'),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='docs/evaluation.md describes what is measured.',
    )
    parser.add_argument(
        '--scenes',
        help='comma-separated bundled scene names, scene files or folders of '
        'scene files (default: every bundled scene; "" for none)',
    )
    parser.add_argument(
        '--clusters',
        type=_clusters,
        metavar='SPLIT:N[:START]',
        help='also N generated occluded clusters of the split tuning or held_out '
        '(planning.clusters: kinds below/front/side/above/mixed/control in turn), seeds '
        'START, START+1, ... of the split (default 0)',
    )
    parser.add_argument(
        '--in-process',
        action='store_true',
        help='no ROS graph: the same physics and goal checks as harvester_sim_node, in '
        '--jobs worker processes (default: over ROS, as the nodes run)',
    )
    parser.add_argument(
        '--random',
        type=bounded_int(0, MAX_CLUSTERS),
        metavar='N',
        help='also N seeded random clusters (default 20; 0 '
        'when --scenes or --clusters is given)',
    )
    parser.add_argument(
        '--seed', type=bounded_int(0, MAX_SEED), default=0,
        help='the random clusters use seeds S, S+1, ... (default 0)'
    )
    parser.add_argument(
        '--modes',
        default=','.join(MODES),
        help=f'comma-separated, of {",".join(MODES)} (default all), and '
        f'{_evaluation.CLOSED_LOOP} (I-ProMP with the closed loop)',
    )
    parser.add_argument('--output', type=Path, help='results, bags, logs and scenes go here '
                        '(default runs/evaluate-<timestamp>)')
    parser.add_argument(
        '--quick',
        action='store_true',
        help=f'CI size: {",".join(OCCLUDED)} and {QUICK_RANDOM} random '
        'clusters, every mode, a 30 s pick timeout',
    )
    parser.add_argument(
        '--jobs',
        type=bounded_int(1, MAX_WORKERS),
        default=1,
        help='modes run at once, each on its own ROS domain '
        '(ROS_DOMAIN_ID + k); with --in-process, worker processes; default 1',
    )
    parser.add_argument(
        '--timeout', type=finite_float(0.0, MAX_WAIT_S, low_open=True),
        help='wall seconds one pick may take (default 60; --quick 30)'
    )
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.add_argument(
        '--perception', default='truth',
        help='what the planner is told: truth (default), camera (the simulated '
        'RGB-D camera and detector model of config/harvester_sim.yaml, fused by the tracker) or '
        'noise:SIGMA[:PERSISTENT[:DROP]] (the truth with Gaussian errors, m); several, '
        'comma-separated (truth,camera), run every pick on each in turn, their tables side by '
        'side in one results.md; docs/perception.md')
    parser.add_argument(
        '--set', action='append', default=[], metavar='NAME=VALUE',
        help='a planner parameter of config/planner.yaml for this run (--in-process), e.g. '
        '--set tracking.target_rise_sigmas=2 (VALUE read as YAML); repeat for more; --sweep for '
        'several values')
    parser.add_argument(
        '--engine', choices=ENGINES, default=ENGINES[0],
        help='with --in-process, where the picks run: local (default: --jobs worker processes on '
        'this machine) or ray (a Ray task per pick: a local Ray of --jobs CPUs, or the cluster '
        'of --address); docs/evaluation.md')
    parser.add_argument(
        '--address', metavar='ADDR',
        help='--engine ray: join the Ray cluster at ADDR (host:port of `ray start --head`, or '
        'auto) instead of starting a local one; --jobs is then ignored')
    parser.add_argument(
        '--retries', type=bounded_int(0, 100), default=RETRIES,
        help=f'times a pick lost with its worker is run again (default {RETRIES}); with the local '
        'engine, times the pool is restarted')
    parser.add_argument(
        '--resume', type=Path, metavar='DIR',
        help='go on with the --in-process run in DIR (its --output) where it stopped: its own '
        'options come from DIR/run.json, its finished picks from DIR/picks.jsonl; only '
        f'{", ".join(RESUME_OPTIONS)} may be given beside it')
    parser.add_argument(
        '--sweep', action='append', default=[], metavar='NAME=V1,V2,...',
        help='evaluate every value of a planner parameter of config/planner.yaml (VALUEs read as '
        'YAML); repeat for a grid of every combination (--in-process). results.csv gets a column '
        'per swept parameter, results.md a row per configuration and kind')
    parser.add_argument(
        '--split', choices=tuple(SPLITS), default='tuning',
        help='the split of generated clusters a --sweep may tune on (default tuning): a sweep '
        "over another split's --clusters is refused, since choosing parameters on the held-out "
        'clusters voids them as a test; give --split held_out to sweep there knowingly')
    args = parser.parse_args(argv)
    if args.resume is not None:
        args = _resumed(parser, args, list(sys.argv[1:] if argv is None else argv))
    chosen = args.scenes is not None or args.clusters
    if args.scenes is None:
        args.scenes = ','.join(OCCLUDED) if args.quick else ','.join(p.stem for p in scene_paths())
    if args.random is None:
        # random clusters are added to the default set only, not to a chosen one
        args.random = 0 if chosen else QUICK_RANDOM if args.quick else 20
    if args.timeout is None:
        args.timeout = 30.0 if args.quick else 60.0
    lanes = len(_evaluation.ALL_MODES)
    if not args.in_process and args.jobs > lanes:
        # over ROS a job is a mode's graph on a domain of its own: no more jobs than modes
        parser.error(f"argument --jobs: '{args.jobs}': give an integer from 1 to {lanes} "
                     '(without --in-process)')
    specs = _list(args.perception)
    if not specs or len(set(specs)) != len(specs):
        parser.error(f'--perception {args.perception!r}: give each perception at most once')
    in_process_only = [name for name, given in (
        ('--set', args.set), ('--sweep', args.sweep), ('--resume', args.resume),
        ('--engine ray', args.engine == 'ray')) if given]
    if in_process_only and not args.in_process:
        parser.error(f'{in_process_only[0]} needs --in-process (over ROS, give the nodes '
                     '-p NAME:=VALUE)')
    if args.address and args.engine != 'ray':
        parser.error('--address needs --engine ray')
    args.cluster_split, args.cluster_count, args.cluster_start = args.clusters or (None, 0, 0)
    if args.sweep and args.cluster_split and args.cluster_split != args.split:
        parser.error(f'--sweep over --clusters {args.cluster_split}:...: a sweep chooses '
                     f'parameters, and choosing them on the {args.cluster_split} split voids it '
                     f'as a test; sweep --clusters {args.split}:N, or give --split '
                     f'{args.cluster_split} to sweep there knowingly')
    args.plans = _plans(parser, args, specs)
    return args


def _yaml_values(option: str, text: str) -> list:
    """Return the comma-separated YAML values of ``text`` (commas in brackets are a value's)."""
    import yaml

    items, depth, current = [], 0, ''
    for char in text:
        depth += char in '[{' and 1 or (char in ']}' and -1 or 0)
        if char == ',' and depth == 0:
            items.append(current)
            current = ''
        else:
            current += char
    items.append(current)
    try:
        values = [yaml.safe_load(item) for item in items if item.strip()]
    except yaml.YAMLError as exc:
        raise ValueError(f'{option} {text!r}: a VALUE is not YAML ({exc})') from None
    if not values:
        raise ValueError(f'{option} {text!r}: give at least one VALUE')
    return values


def _plans(parser: argparse.ArgumentParser, args: argparse.Namespace, specs: list[str]) -> list:
    """Return every way of planning the run asks for.

    That is each perception, with each configuration of the sweep (the default parameters, with
    --set's, when there is none).
    """
    import itertools

    from iprompt_ros.config.params import PlannerParams
    from iprompt_ros.errors import IPrompError
    from iprompt_ros.evaluation.engines import Setting
    from iprompt_ros.evaluation.runs import Planned

    import yaml

    flat = {}
    for item in args.set:
        name, sep, text = item.partition('=')
        if not sep or not name.strip():
            parser.error(f'--set {item!r}: give NAME=VALUE')
        try:
            flat[name.strip()] = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            parser.error(f'--set {item!r}: VALUE is not YAML ({exc})')
    grid = {}
    for item in args.sweep:
        name, sep, text = item.partition('=')
        if not sep or not name.strip():
            parser.error(f'--sweep {item!r}: give NAME=V1,V2,...')
        if name.strip() in grid or name.strip() in flat:
            parser.error(f'--sweep {item!r}: {name.strip()} is given twice')
        try:
            grid[name.strip()] = _yaml_values('--sweep', text)
        except ValueError as exc:
            parser.error(str(exc))
    configurations = []
    try:
        base = PlannerParams.default().replace(**flat)
        for values in itertools.product(*grid.values()):
            swept = tuple(zip(grid, values))
            configurations.append((swept, base.replace(**dict(swept)) if swept else base))
    except (IPrompError, TypeError, ValueError) as exc:
        parser.error(f'--set/--sweep: {exc}')
    args.planner_params = base if flat else None
    current = base.to_flat()
    args.current = tuple((name, current[name]) for name in grid)
    plans = []
    for spec in specs:
        for swept, params in configurations:
            perception = None       # the truth: nothing to load (nor pybullet to import)
            if spec != 'truth':
                try:
                    from iprompt_ros.evaluation.perception import perception_from_spec
                    from iprompt_ros.sim.params import SimParams
                    perception = perception_from_spec(spec, SimParams.default(), params.tracking)
                except ValueError as exc:
                    parser.error(str(exc))
            plans.append(Planned(Setting(params, perception), spec, swept))
    return plans


#: What --resume may be given with: options that do not change the picks' results.
RESUME_OPTIONS = ('--jobs', '--engine', '--address', '--retries', '--no-progress')


def _resumed(parser: argparse.ArgumentParser, args: argparse.Namespace,
             argv: list[str]) -> argparse.Namespace:
    """Return the options of the run in ``args.resume``, with the RESUME_OPTIONS given now."""
    from iprompt_ros.evaluation.journal import JournalError, read_run_file

    given = [token.split('=')[0] for token in argv if token.startswith('--')]
    others = [g for g in given if g not in ('--resume', *RESUME_OPTIONS)]
    if others:
        parser.error(f'--resume takes the run\'s own options from its run.json: give only '
                     f'{", ".join(RESUME_OPTIONS)} beside it, not {others[0]}')
    try:
        saved = read_run_file(args.resume)
    except JournalError as exc:
        parser.error(f'--resume: {exc}')
    now = []
    skip = False
    for token in argv:
        if skip:
            skip = False
        elif token == '--resume':
            skip = True
        elif not token.startswith('--resume='):
            now.append(token)
    resumed = parser.parse_args([*saved, *now])
    resumed.output, resumed.resume = args.resume, args.resume
    resumed.saved_argv = saved
    return resumed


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
        known = _evaluation.ALL_MODES
        unknown = [m for m in modes if m not in known]
        if unknown or not modes or len(set(modes)) != len(modes):
            raise SetupError(
                f'--modes {args.modes!r}: give each of {", ".join(known)} at most once'
            )
        modes = [m for m in known if m in modes]
        try:
            base_domain = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
        except ValueError:
            raise SetupError(
                f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]!r} is not a number'
            ) from None
        jobs = args.jobs if args.in_process else min(args.jobs, len(modes))
        if not args.in_process and (base_domain < 0 or base_domain + jobs - 1 > MAX_DOMAIN):
            raise SetupError(
                f'--jobs {jobs} needs ROS domains {base_domain} to {base_domain + jobs - 1}; '
                f'Fast DDS takes 0 to {MAX_DOMAIN}'
            )
        try:
            import tqdm  # noqa: F401
            if not args.in_process:
                import control_msgs.action  # noqa: F401
                import rclpy  # noqa: F401
            if args.engine == 'ray':
                import ray  # noqa: F401
        except ImportError as exc:
            raise SetupError(
                f'{exc.name} cannot be imported ({exc}): run `make setup` or source ROS 2 Jazzy'
            ) from None
        bundled = load_scenes(_list(args.scenes))
        if not bundled and not args.random and not args.cluster_count:
            raise SetupError('nothing to evaluate: no scenes and --random 0')
        output = (
            args.output or Path('runs') / f'evaluate-{time.strftime("%Y%m%d-%H%M%S")}'
        ).resolve()
        existing = [output / name for name in ('results.csv', 'bags', 'logs', JOURNAL)
                    if (output / name).exists()]
        if existing and args.resume is None:
            raise SetupError(f'{existing[0]} exists already: give a new --output directory')
        try:
            output.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SetupError(f'cannot create {output}: {exc.strerror}') from None
        if args.in_process and args.resume is None:
            write_run_file(output, sys.argv[1:] if argv is None else argv)
        clusters = []
        if args.cluster_split:
            from iprompt_ros.planning.clusters import cluster_set
            clusters = cluster_set(args.cluster_split, args.cluster_count, args.cluster_start)
        specs = pick_specs(
            bundled, range(args.seed, args.seed + args.random), output / 'scenes', clusters
        )
    except SetupError as exc:                  # bad input: exit 2, as every command line here
        print(f'iprompt-evaluate: {exc}', file=sys.stderr)
        return 2
    print(f'evaluating {len(specs)} pick(s) x {len(modes)} mode(s) ({", ".join(modes)}); '
          f'ROS_DOMAIN_ID={base_domain}' + (f'..{base_domain + jobs - 1}' if jobs > 1 else '') +
          f'; output {output}', flush=True)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        if args.in_process:
            result = run_in_process(specs, modes, args.plans, jobs, progress=not args.no_progress,
                                    engine=args.engine, address=args.address,
                                    retries=args.retries, directory=output)
        else:
            from iprompt_ros.evaluation.perception import ros_arguments
            result = None
            for plan in args.plans:
                label = plan.perception
                # several perceptions: each its own bags and logs
                where = output / label.replace(':', '_') if len(args.plans) > 1 else output
                part = run(specs, modes, where, args.timeout, jobs, base_domain,
                           progress=not args.no_progress,
                           arguments=ros_arguments(plan.setting.perception))
                for row in part.rows:
                    row.perception = label
                result = part if result is None else result.merged(part)
                if part.interrupted or part.error:
                    break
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
        notes.append(
            f'{result.retries} pick(s) were loaded and tried again: the planner had planned on '
            'the previous scene\'s detections (their first tries are not counted).'
        )
    if jobs > 1:
        what = 'worker processes' if args.in_process else 'modes'
        notes.append(
            f'{jobs} {what} ran at once (--jobs): on a machine with few cores that slows '
            'planning, so plan times read higher than in a run with --jobs 1.'
        )
    if args.resume is not None:
        command = shlex.join(['iprompt-evaluate', *args.saved_argv]) + f' (resumed: {command})'
    (output / 'results.md').write_text(markdown(result.rows, modes, labels, command, wall, notes,
                                                args.current))
    told = perceptions(result.rows)
    for perception in told:
        mine = [r for r in result.rows if r.perception == perception]
        print()
        if len(told) > 1:
            print(f'planned on {perception}:')
        if swept_names(mine):
            print(sweep_table(mine, modes))
            best, clean, spoiled = best_configuration(mine, current=args.current)
            kept = ', the current values' if same_configuration(best, args.current) else ''
            print(f'most clean I-ProMP picks of occluded clusters: {configuration_label(best)} '
                  f'({clean} clean, {spoiled} spoiled{kept})')
            continue
        print(summary_table(mine, modes))
        by_kind = kind_table(mine, modes)
        if by_kind:
            print()
            print(by_kind)
    print()
    print(
        f'{len(result.rows)} pick(s) in {wall:.0f} s; results: {output / "results.csv"}, '
        f'{output / "results.md"}'
    )
    if args.in_process:
        print(_account(result, args.engine, wall))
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
        print(
            f'iprompt-evaluate: {harness} pick(s) could not be run (see the reason column)',
            file=sys.stderr,
        )
        return 3
    return 0


def _account(result, engine: str, wall: float) -> str:
    """Return the run's honest last line: what ran, what failed, what was retried, how fast."""
    not_run = sum(r.outcome in HARNESS_FAILURES or r.outcome in ('refused', 'not_pickable')
                  for r in result.rows)
    resumed = f', {result.resumed} read back from the journal' if result.resumed else ''
    return (f'{engine}: {result.ran} pick(s) run now{resumed}; {not_run} of '
            f'{len(result.rows)} refused or not run; {result.worker_retries} retried after a '
            f'worker was lost, {result.lost} lost for good; {wall:.1f} s wall, '
            f'{result.ran / max(wall, 1e-9):.2f} picks/s')


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt()


if __name__ == '__main__':
    sys.exit(main())
