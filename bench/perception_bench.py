#!/usr/bin/env python3
"""What perception costs: a frame rendered and detected, and the tracker's update; asserts nothing.

Per detection frame, on bundled scenes and tuning clusters, in the same run:

- ``truth``: the detector of ``detector.source: truth`` (no frame rendered);
- ``camera``: every view of ``config/harvester_sim.yaml``'s camera rendered by pybullet's
  TinyRenderer, then the camera detector model;
- the tracker's update with that frame's camera detections (planner_node's cost per
  Detection3DArray), timed apart from the rendering, as planner_node runs in its own process.

It prints the wall time per frame and the real-time factor harvester_sim_node could keep at its
``detection_rate`` if perception were all it did: ``1 / (rate * frame time)``. The issue's bar is a
demo at >= 5x real time with the camera on, and <= 0.5 ms of tracking per frame.

    .venv/bin/python bench/perception_bench.py [--repeats 20] [--clusters 12]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import numpy as np  # noqa: E402

from iprompt_ros.config.params import PlannerParams  # noqa: E402
from iprompt_ros.perception.camera import Camera  # noqa: E402
from iprompt_ros.perception.detector import detector_model  # noqa: E402
from iprompt_ros.perception.tracker import FruitTracker  # noqa: E402
from iprompt_ros.planning.clusters import cluster_set  # noqa: E402
from iprompt_ros.planning.scene import load_scene  # noqa: E402
from iprompt_ros.sim.camera import observe  # noqa: E402
from iprompt_ros.sim.harvester import Harvester  # noqa: E402
from iprompt_ros.sim.params import SimParams  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=20, help='frames per scene')
    parser.add_argument('--clusters', type=int, default=12, help='tuning clusters')
    args = parser.parse_args(argv)
    sim = SimParams.default()
    tracking = PlannerParams.default().tracking
    rate = sim.detection_rate
    cameras = Camera.views(sim.camera)
    harvester = Harvester()
    scenes = [load_scene(n) for n in ('c_iv', 'fig7b', 'c_iii')] + cluster_set('tuning',
                                                                               args.clusters)
    times: dict[str, list[float]] = {'truth': [], 'camera': [], 'tracker': []}
    streams = []
    for scene in scenes:
        harvester.load_scene(scene)
        models = {'truth': (detector_model(dataclasses.replace(sim.detector, source='truth')), ()),
                  'camera': (detector_model(dataclasses.replace(sim.detector, source='camera')),
                             cameras)}
        stream = []
        for k in range(args.repeats):
            for name, (model, views) in models.items():
                began = time.perf_counter()
                found = model(observe(harvester.world, 0.1 * k, scene.frame_id, views))
                times[name].append(time.perf_counter() - began)
                if name == 'camera':
                    stream.append(found)
        streams.append(stream)
    # the tracker apart from the rendering, as planner_node runs it (in its own process): each
    # scene's stream of camera detections, three times over
    for _ in range(3):
        for stream in streams:
            tracker = FruitTracker(tracking)
            for found in stream:
                began = time.perf_counter()
                tracker.update(found)
                tracker.estimates()
                times['tracker'].append(time.perf_counter() - began)
    print(f'{len(scenes)} scenes x {args.repeats} frames; {len(cameras)} camera view(s) of '
          f'{sim.camera.width}x{sim.camera.height}; detection_rate {rate:g} Hz')
    print('| per frame | median (ms) | p95 (ms) | real-time factor at detection_rate |')
    print('|---|---|---|---|')
    for name, values in times.items():
        ms = np.array(values) * 1e3
        factor = 1.0 / (rate * np.median(values)) if name != 'tracker' else float('nan')
        print(f'| {name} | {np.median(ms):.2f} | {np.percentile(ms, 95):.2f} | '
              + (f'{factor:.1f}x |' if name != 'tracker' else '- |'))
    ratio = np.median(times['camera']) / np.median(times['truth'])
    print(f'camera / truth per frame: {ratio:.0f}x (the same run)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
