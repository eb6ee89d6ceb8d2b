"""``iprompt-plan SCENE.yaml [--target ID] [--json]``: plan the picks of a scene file.

Without ``--target`` every ripe fruit is planned in turn (cyclic picking from the arm's home
position). The parameters pass planner_node's checks first: the planner they make must stay within
planner_node's plan budget and plan the reference scenes (:func:`build_planner`), so a set the node
refuses is refused here, with the same reason. Errors in the scene, the parameter file or the plan
are printed as one line and give exit status 2 (a FIFO, device or directory given as a file is
refused, not read).
"""

from __future__ import annotations

import json
import sys
from typing import Sequence

from iprompt_ros.behaviour.plan_checks import build_planner, plan_budget, reference_scenes
from iprompt_ros.cli import run_command
from iprompt_ros.cli.arguments import ArgumentParser
from iprompt_ros.config.params import PlannerNodeParams, PlannerParams
from iprompt_ros.errors import IPrompError
from iprompt_ros.planning.picking import Plan
from iprompt_ros.planning.scene import Scene


def describe(plan: Plan) -> str:
    """One human-readable line per push, after a header line for the plan."""
    lines = [
        f'{plan.target_id}: {len(plan.pushes)} push(es), execution {plan.duration:.2f} s, '
        f'plan {plan.plan_time_s * 1e3:.2f} ms'
        + (f', {plan.clipped_samples} samples clipped to the joint limits' if plan.clipped else '')
    ]
    for push in plan.pushes:
        sign = '+' if push.direction.sum() > 0 else '-'
        axis = 'i' if push.direction_name == 'v1' else 'j'
        lines.append(f'  push {push.fruit_id} along {push.direction_name} ({sign}{axis}) by '
                     f'{push.displacement * 100:.2f} cm (d_theta {push.d_theta:.3f} rad)')
    for decision in plan.sip.decisions:
        if decision.action != 'push':
            lines.append(f'  {decision.fruit_id}: {decision.action}, {decision.reason}')
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(prog='iprompt-plan', description=__doc__.splitlines()[0])
    parser.add_argument('scene', help='scene file (YAML)')
    parser.add_argument(
        '--target', help='id of the ripe fruit to pick (default: every ripe fruit)'
    )
    parser.add_argument(
        '--params', help='ROS parameter file (default: the bundled config/planner.yaml)'
    )
    parser.add_argument(
        '--json', action='store_true', help='print one JSON object (a list without --target)'
    )
    args = parser.parse_args(argv)

    def work() -> None:
        params = PlannerParams.from_yaml(args.params) if args.params else PlannerParams.default()
        scene = Scene.from_yaml(args.scene)
        # planner_node's own checks, with its default budget and tolerance
        node = PlannerNodeParams.default()
        planner = build_planner(params, plan_budget(lambda name: getattr(node, name)),
                                node.plan_tolerance, reference_scenes())
        if args.target is not None:
            plans = [planner.plan(params.arm.home_position, args.target, scene)]
        else:
            plans = planner.plan_all(scene)
        if args.json:
            data = [plan.to_dict() for plan in plans]
            json.dump(data[0] if args.target is not None else data, sys.stdout)
            sys.stdout.write('\n')
        else:
            for plan in plans:
                print(describe(plan))
    # Bad files and plans exit 2 in one line; anything unexpected exits 1, also in one line.
    return run_command('iprompt-plan', args.scene, work, (IPrompError,))


if __name__ == '__main__':
    sys.exit(main())
