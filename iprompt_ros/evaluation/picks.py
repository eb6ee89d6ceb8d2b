"""What an evaluation picks: the scenes and one :class:`PickSpec` per ripe fruit.

The scenes are bundled ones, files, folders, random and generated clusters; each fruit is picked
from home in a freshly reset scene.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from iprompt_ros.errors import printable
from iprompt_ros.planning.scene import Scene

#: The ways to pick that every evaluation compares, and I-ProMP with its closed loop on.
MODES = ('iprompt', 'no_push', 'vertical')
CLOSED_LOOP = 'iprompt_closed'
ALL_MODES = MODES + (CLOSED_LOOP,)


class SetupError(Exception):
    """The evaluation cannot start (bad option, missing package, nodes that do not come up)."""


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
        The scene the simulation loads (to recognise its detections, and for the vertical
        approach).
    target : str
        The ripe fruit nearest home: the one the planner goes for.
    """

    scene: str
    source: str
    layout: Scene
    target: str


def home_position() -> np.ndarray:
    from iprompt_ros.config.params import PlannerParams
    return np.asarray(PlannerParams.default().arm.home_position, dtype=float)


def load_scenes(names: Sequence[str]) -> list[tuple[str, str, Scene]]:
    """``(label, source, scene)`` per bundled scene name or scene file.

    Raises SetupError if one cannot be read.
    """
    from iprompt_ros.config.resources import scene_file
    from iprompt_ros.errors import IPrompError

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
        try:
            scene = Scene.from_yaml(scene_file(name))
        except (IPrompError, OSError) as exc:
            raise SetupError(str(exc)) from None
        if not scene.ripe_ids:
            raise SetupError(f'scene {name!r} has no ripe fruit to pick')
        loaded.append((scene.name, source, scene))
    return loaded


def pick_specs(scenes: Sequence[tuple[str, str, Scene]], random_seeds: Sequence[int],
               scene_dir: Path, clusters: Sequence[Scene] = ()) -> list[PickSpec]:
    """Return the picks of ``scenes`` and of one random cluster per seed.

    ``scenes`` come from :func:`load_scenes`. Random clusters, and the scenes of later picks in
    scenes with several ripe fruits, are written into ``scene_dir`` as scene files.
    """
    from iprompt_ros.planning.clusters import random_cluster
    from iprompt_ros.planning.picking import pick_order

    home = home_position()
    specs: list[PickSpec] = []
    sources = list(scenes)
    if random_seeds:
        scene_dir.mkdir(parents=True, exist_ok=True)
    for seed in random_seeds:
        try:
            scene = random_cluster(int(seed))
        except RuntimeError as exc:
            # no room for its neighbours: that seed gives no cluster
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
        order = pick_order(scene, home, chain=False)   # every pick starts from home
        for k, target in enumerate(order):
            layout = scene
            if k:
                # The k-th pick finds the scene without the ripe fruits nearer home (already
                # picked).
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
    # a description is free text: a newline in it would end the comment and write YAML
    comment = printable(scene.description or scene.name)
    path.write_text(f'# {comment}, written by iprompt-evaluate\n'
                    + yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
