"""``iprompt-demo``: the main job. Plans every bundled scene and prints what SIP decided.

Per scene and ripe fruit (cyclic picking): the pushed neighbours, their pushing direction and
displacement, and the plan time.
"""

from __future__ import annotations

import sys

from iprompt_ros.planner import IProMPPlanner
from iprompt_ros.resources import scene_paths
from iprompt_ros.scene import Scene
from iprompt_ros.tools.plan import describe


def main() -> int:
    planner = IProMPPlanner()
    print(f'{"scene":12s} {"target":8s} {"pushes":40s} {"plan ms":>8s} {"exec s":>7s}')
    for path in scene_paths():
        scene = Scene.from_yaml(path)
        for plan in planner.plan_all(scene):
            pushes = ', '.join(f'{p.fruit_id} {p.direction_name}{"+" if p.direction.sum() > 0 else "-"} '
                               f'{p.displacement * 100:.1f}cm' for p in plan.pushes) or '-'
            print(f'{scene.name:12s} {plan.target_id:8s} {pushes:40s} {plan.plan_time_s * 1e3:8.2f} '
                  f'{plan.duration:7.2f}')
    print('\nDetails per plan (iprompt-plan SCENE.yaml prints the same for one scene):')
    for path in scene_paths():
        scene = Scene.from_yaml(path)
        print(f'\n{scene.name}: {scene.description}')
        for plan in planner.plan_all(scene):
            print(describe(plan))
    return 0


if __name__ == '__main__':
    sys.exit(main())
