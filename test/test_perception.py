"""The camera, the detector models and the tracker; a pick over DDS on camera detections."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from iprompt_ros.config.params import PlannerParams
from iprompt_ros.perception.camera import Camera
from iprompt_ros.perception.detections import Detections, Observation
from iprompt_ros.perception.detector import (CameraDetector, NoiseDetector, TruthDetector,
                                             fit_sphere)
from iprompt_ros.perception.tracker import FruitTracker
from iprompt_ros.planning.scene import Scene, load_scene
from iprompt_ros.sim.params import SimParams

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

SIM = SimParams.default()
TRACKING = PlannerParams.default().tracking
QUIET = dataclasses.replace(SIM.detector, source='camera', miss_probability=0.0,
                            ripeness_error=0.0, lateral_noise=0.0, depth_noise=0.0,
                            depth_noise_quadratic=0.0, persistent_error=0.0)


@pytest.fixture(scope='module')
def harvester():
    from iprompt_ros.sim.harvester import Harvester

    h = Harvester()
    yield h
    h.world.close()


def _observe(harvester, scene: Scene, cameras):
    from iprompt_ros.sim.camera import observe

    harvester.load_scene(scene)
    return observe(harvester.world, 0.0, scene.frame_id, cameras)


def test_a_view_projects_what_it_back_projects():
    camera = Camera.views(SIM.camera)[0]
    points = np.array([[0.0, 0.25, 0.3], [0.05, 0.3, 0.25]])
    uvz = camera.project(points)
    back = camera.back_project(uvz[:, 0] - 0.5, uvz[:, 1] - 0.5, uvz[:, 2])
    np.testing.assert_allclose(back, points, atol=1e-12)
    # the optical axis passes through look_at
    centre = camera.project(np.asarray(SIM.camera.look_at[:3])[None])[0]
    assert centre[:2] == pytest.approx(camera.centre)


def test_the_camera_sees_what_the_scene_holds_and_not_a_fruit_behind_another(harvester):
    """A fruit straight behind another, on the camera's ray, has no visible pixel: not detected."""
    camera = Camera.views(SIM.camera)[0]
    front = np.array([0.0, 0.25, 0.3])
    ray = front - camera.position
    behind = front + 0.05 * ray / np.linalg.norm(ray)
    beside = np.array([0.08, 0.28, 0.3])
    positions = np.array([front, behind, beside])
    roots = positions.copy()
    roots[:, 2] = 0.4
    scene = Scene(ids=('front', 'behind', 'beside'), ripe=np.array([True, True, False]),
                  positions=positions, stem_roots=roots, table_top_z=0.4)
    observation = _observe(harvester, scene, [camera])
    labels = observation.frames[0].labels
    assert (labels == 0).sum() > 100 and (labels == 2).sum() > 100
    assert (labels == 1).sum() == 0
    found = CameraDetector(QUIET)(observation)
    assert sorted(found.truth.tolist()) == [0, 2]
    # the known radius fitted to the visible surface: within a millimetre (the mesh's facets)
    for k, i in enumerate(found.truth.tolist()):
        assert np.linalg.norm(found.positions[k] - positions[i]) < 1.5e-3
    assert found.ripe[list(found.truth).index(2)] == np.False_


@pytest.mark.parametrize('scene_name', ['c_iii', 'fig7b', 'c_iv'])
def test_rendering_the_fruits_window_shows_the_detector_what_the_whole_frame_does(
        harvester, scene_name):
    """Every fruit pixel lies in the window, labelled alike; its detections are the whole's."""
    from iprompt_ros.sim.camera import fruit_window, render

    harvester.load_scene(load_scene(scene_name))
    for camera in Camera.views(SIM.camera):
        whole = render(harvester.world, camera, whole=True)
        part = render(harvester.world, camera)
        left, top, width, height = fruit_window(harvester.world, camera)
        assert part.labels.shape == (height, width) == part.depth.shape
        assert (part.camera.width, part.camera.height) == (width, height)
        inside = whole.labels[top:top + height, left:left + width]
        assert (whole.labels >= 0).sum() == (inside >= 0).sum() > 0
        np.testing.assert_array_equal(inside, part.labels)
        np.testing.assert_allclose(part.depth, whole.depth[top:top + height, left:left + width],
                                   atol=1e-5)
        fruit = harvester.world.fruits.positions()[:1]
        np.testing.assert_allclose(part.camera.project(fruit)[:, :2],
                                   whole.camera.project(fruit)[:, :2] - [left, top])
        observation = dataclasses.replace(
            _observe(harvester, load_scene(scene_name), []), frames=(whole,))
        from_whole = CameraDetector(QUIET)(observation)
        from_part = CameraDetector(QUIET)(dataclasses.replace(observation, frames=(part,)))
        assert from_whole.truth.tolist() == from_part.truth.tolist()
        np.testing.assert_allclose(from_part.positions, from_whole.positions, atol=1e-5)


def test_the_visible_centroid_is_a_radius_short_and_the_sphere_fit_is_not(harvester):
    camera = Camera.views(SIM.camera)[0]
    observation = _observe(harvester, load_scene('c_iii'), [camera])
    truth = observation.positions
    sphere = CameraDetector(QUIET)(observation)
    surface = CameraDetector(dataclasses.replace(QUIET, centre='surface'))(observation)
    sphere_error = np.linalg.norm(sphere.positions - truth[sphere.truth], axis=1)
    surface_error = np.linalg.norm(surface.positions - truth[surface.truth], axis=1)
    assert sphere_error.max() < 1.5e-3
    assert surface_error.min() > 0.5 * SIM.fruit.radius


def test_depth_noise_grows_with_the_square_of_the_range():
    detector = CameraDetector(SIM.detector)
    lateral, along = detector.sigmas(np.array([0.2, 0.4, 0.8]), 230.0)
    p = SIM.detector
    assert along == pytest.approx(p.depth_noise + p.depth_noise_quadratic * np.array(
        [0.04, 0.16, 0.64]))
    assert lateral == pytest.approx(p.lateral_noise * np.array([0.2, 0.4, 0.8]) / 230.0)


@given(st.floats(0.0, 0.01), st.integers(0, 2 ** 31 - 1))
@settings(max_examples=30, deadline=None)
def test_fit_sphere_finds_the_centre_of_a_cap(noise, seed):
    rng = np.random.default_rng(seed)
    centre, radius = rng.uniform(-1, 1, 3), 0.015
    directions = rng.normal(size=(200, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    cap = directions[directions[:, 1] < -0.3]            # the side a camera at -y sees
    points = centre + radius * cap + rng.normal(0, noise * 1e-3, cap.shape)
    start = points.mean(axis=0) + np.array([0.0, radius, 0.0])
    assert np.linalg.norm(fit_sphere(points, radius, start) - centre) < 2e-4 + 3 * noise * 1e-3


def _stream(seed: int, frames: int, sigma: float, drop: float):
    """Yield a noisy, shuffled, dropping detector's frames of five still fruits."""
    rng = np.random.default_rng(seed)
    positions = rng.uniform([-0.1, 0.2, 0.2], [0.1, 0.3, 0.35], (5, 3))
    ripe = np.array([True, False, True, False, False])
    roots = positions.copy()
    roots[:, 2] = 0.4
    detector = NoiseDetector(dataclasses.replace(SIM.detector, noise_sigma=sigma,
                                                 noise_persistent=0.0, noise_drop=drop), seed)
    for k in range(frames):
        observation = Observation(tuple(f'f{i}' for i in range(5)), positions, roots, ripe,
                                  0.015, 0.1 * k)
        yield positions, ripe, detector(observation)


@pytest.mark.parametrize('seed', range(6))
def test_the_tracker_converges_on_a_noisy_shuffled_dropping_stream(seed):
    tracker = FruitTracker(TRACKING)
    for positions, ripe, found in _stream(seed, 30, 0.004, 0.2):
        tracker.update(found)
    estimates = tracker.estimates()
    assert sorted(estimates.truth.tolist()) == [0, 1, 2, 3, 4]     # one track per fruit
    for k, i in enumerate(estimates.truth.tolist()):
        # 30 frames of 4 mm, 20 % dropped: the fused error is about 4 / sqrt(24) mm
        assert np.linalg.norm(estimates.positions[k] - positions[i]) < 3.5e-3
        assert estimates.ripe[k] == ripe[i]
        # ... and the filter says so: the random walk's steady state with 4 mm frames at 10 Hz,
        # sqrt(sqrt(q dt R)) = 1.6 mm
        assert np.sqrt(np.linalg.eigvalsh(estimates.covariances[k])[-1]) < 2.0e-3


def test_a_fruit_missing_from_frames_keeps_its_name_and_a_ripe_error_does_not_rename():
    """ClosedLoop.track handed ``ripe_0`` to a neighbour after one frame without the target."""
    tracker = FruitTracker(TRACKING)
    target = np.array([0.0, 0.25, 0.3])
    neighbour = np.array([0.02, 0.25, 0.27])
    roots = np.array([[0.0, 0.25, 0.4], [0.02, 0.25, 0.4]])

    def frame(stamp, rows, ripe):
        rows = np.asarray(rows, dtype=int)
        positions = np.array([target, neighbour])[rows]
        return Detections(tuple(f'd{k}' for k in range(len(rows))), positions,
                          np.broadcast_to(np.eye(3) * 1e-6, (len(rows), 3, 3)).copy(),
                          np.asarray(ripe, dtype=bool), np.ones(len(rows)), roots[rows], stamp,
                          truth=rows)

    for k in range(5):
        tracker.update(frame(0.1 * k, [0, 1], [True, False]))
    names = {t.truth: t.name for t in tracker.confirmed()}
    tracker.update(frame(0.5, [1], [True]))            # the target hidden, the neighbour "ripe"
    tracker.update(frame(0.6, [1, 0], [False, True]))
    assert {t.truth: t.name for t in tracker.confirmed()} == names
    assert [t.ripe for t in sorted(tracker.confirmed(), key=lambda t: t.truth)] == [True, False]


def test_a_pushed_fruit_keeps_its_name_and_leaves_no_ghost_where_it_was():
    """A push moves a fruit 15 mm between frames: beyond its gate, not beyond ``jump_gate``."""
    tracker = FruitTracker(TRACKING)
    still, pushed = np.array([0.0, 0.25, 0.3]), np.array([0.035, 0.25, 0.28])
    root = np.array([[0.0, 0.25, 0.4], [0.035, 0.25, 0.4]])

    def frame(stamp, positions):
        return Detections(('a', 'b'), np.array(positions), np.broadcast_to(
            np.eye(3) * 1e-6, (2, 3, 3)).copy(), np.array([True, False]), np.ones(2), root, stamp,
            truth=np.array([0, 1]))

    for k in range(5):
        tracker.update(frame(0.1 * k, [still, pushed]))
    names = {t.truth: t.name for t in tracker.confirmed()}
    moved = pushed + [0.015, 0.0, 0.0]
    tracker.update(frame(0.5, [still, moved]))
    tracker.update(frame(0.6, [still, moved]))
    assert len(tracker.tracks) == 2
    assert {t.truth: t.name for t in tracker.confirmed()} == names
    estimate = {t.truth: t.mean for t in tracker.confirmed()}[1]
    np.testing.assert_allclose(estimate, moved, atol=1e-4)
    # without the jump, the old track lives on where the fruit was: a ghost 15 mm from it
    ghosts = FruitTracker(dataclasses.replace(TRACKING, jump_gate=0.0))
    for k in range(5):
        ghosts.update(frame(0.1 * k, [still, pushed]))
    ghosts.update(frame(0.5, [still, moved]))
    assert len(ghosts.tracks) == 3


def test_two_tracks_of_one_fruit_are_fused():
    """Two tracks that converged on one fruit (a view each) become one, the older name kept."""
    from iprompt_ros.perception.tracker import Track

    tracker = FruitTracker(TRACKING)
    fruit, root = np.array([0.0, 0.25, 0.3]), np.array([0.0, 0.25, 0.4])
    covariance = np.eye(3) * 0.0015 ** 2
    tracker.tracks = [Track('fruit_0', fruit.copy(), covariance.copy(), 2.0, root, 4, 0.0, 0.0),
                      Track('fruit_1', fruit + [0.0, 0.003, 0.0], covariance.copy(), 1.0, root,
                            3, 0.0, 0.0),
                      Track('fruit_2', fruit + [0.03, 0.0, 0.0], covariance.copy(), -2.0, root,
                            5, 0.0, 0.0)]
    tracker.update(Detections.empty(0.1))
    assert [t.name for t in tracker.tracks] == ['fruit_0', 'fruit_2']
    fused = tracker.tracks[0]
    np.testing.assert_allclose(fused.mean, fruit + [0.0, 0.0015, 0.0], atol=1e-9)
    assert fused.hits == 7 and fused.ripe_odds == pytest.approx(3.0)
    grown = covariance + np.eye(3) * TRACKING.process_noise ** 2 * 0.1   # 0.1 s unseen
    np.testing.assert_allclose(fused.covariance, grown / 2, rtol=1e-6, atol=1e-15)


def test_the_truth_is_reported_as_it_is():
    positions = np.array([[0.0, 0.25, 0.3], [np.nan] * 3])
    roots = np.array([[0.0, 0.25, 0.4]] * 2)
    found = TruthDetector()(Observation(('a', 'b'), positions, roots, np.array([True, False]),
                                        0.015))
    assert found.truth.tolist() == [0] and np.array_equal(found.positions, positions[:1])


def test_in_process_camera_pick_is_planned_on_what_the_camera_sees(harvester):
    """Fig. 7b through the camera and the tracker: the target picked cleanly."""
    from iprompt_ros.evaluation.in_process import evaluate_pick
    from iprompt_ros.evaluation.perception import perception_from_spec
    from iprompt_ros.planning.planner import IProMPPlanner

    planner = IProMPPlanner()
    perception = perception_from_spec('camera', SIM, TRACKING)
    evaluation = evaluate_pick(harvester, planner, load_scene('fig7b'), 'target', 'iprompt',
                               perception=perception, seed=1)
    assert evaluation.clean, evaluation.result
    # the plan was made on the tracker's names, not the scene's
    assert all(name.startswith('fruit_') for name in perception.tracker.estimates().ids)


def test_a_pick_over_dds_planned_on_camera_detections(harness):
    """harvester_sim_node's camera and detector, planner_node's tracker: a clean pick of Fig. 7b.

    Over the synchronous clock, with vision_msgs/Detection3DArray between them.
    """
    from iprompt_ros.graph import HarvesterClient, node_argv

    me = harness.node.get_fully_qualified_name()
    harness.start('harvester_sim_node', node_argv(
        'iprompt_ros.nodes.harvester_sim_node', scene='fig7b', real_time_factor=0.0,
        detector__source='camera', sync__wait_for=f'/planner_node,{me}'))
    planner = harness.start('planner_node', node_argv(
        'iprompt_ros.nodes.planner_node', use_sim_time=True, detections_reliability='reliable',
        detections_input='detection3d'))
    client = HarvesterClient(harness.node, harness.executor)
    assert client.wait_participants(['/planner_node', me], 60.0), planner.tail(20)
    assert client.wait_frames(5, 30.0), planner.tail(20)
    answer = client.pick_next(busy_for=10.0)
    assert answer.success, (answer.message, planner.tail(20))
    assert client.wait_for_picks(1, 60.0), planner.tail(30)
    report = client.pick_reports[0]
    assert report.outcome == report.OUTCOME_CUT and report.clean, (report, planner.tail(30))
    # the plan was made on the tracker's fruits, not the simulation's names
    plan = client.plan_reports[-1] if client.plan_reports else None
    assert plan is not None and plan.target_id.startswith('fruit_')
    # and says how unsure they were: the target sure enough to pick, none unsure
    assert 0.0 < plan.target_sigma <= TRACKING.max_target_sigma, plan.target_sigma
    assert plan.target_id not in plan.unsure_fruits


def test_the_plan_report_names_how_unsure_the_detections_were():
    from iprompt_ros.ros.reports import uncertainty

    scene = dataclasses.replace(load_scene('c_iii'), sigmas=[0.001, 0.004, 0.0, 0.0, 0.0])
    sigma, unsure = uncertainty(scene, scene.ids[0], 0.003)
    assert sigma == pytest.approx(0.001) and unsure == [scene.ids[1]]
    assert uncertainty(load_scene('c_iii'), 'target', 0.003) == (0.0, [])


def test_the_simulation_publishes_its_views_as_a_camera_driver_does(harness):
    """publish_images: colour and depth Images, CameraInfo, the optical frame on /tf_static."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image
    from tf2_msgs.msg import TFMessage

    from iprompt_ros.graph import node_argv, spin_until

    harness.start('harvester_sim_node', node_argv(
        'iprompt_ros.nodes.harvester_sim_node', scene='c_iv', real_time_factor=1.0,
        camera__publish_images=True, sync__enabled=False))
    got: dict[str, list] = {'color': [], 'depth': [], 'info': [], 'tf': []}
    reliable = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node = harness.node
    subs = [node.create_subscription(Image, 'camera_0/color/image_raw', got['color'].append,
                                     reliable),
            node.create_subscription(Image, 'camera_0/depth/image_raw', got['depth'].append,
                                     reliable),
            node.create_subscription(CameraInfo, 'camera_0/color/camera_info', got['info'].append,
                                     reliable),
            node.create_subscription(TFMessage, '/tf_static', got['tf'].append, latched)]
    try:
        assert spin_until(harness.executor, lambda: all(got.values()), 60.0), {
            k: len(v) for k, v in got.items()}
        colour, depth, info = got['color'][-1], got['depth'][-1], got['info'][-1]
        width, height = SIM.camera.width, SIM.camera.height
        assert (colour.encoding, colour.width, colour.height) == ('rgb8', width, height)
        assert depth.encoding == '32FC1' and len(depth.data) == 4 * width * height
        metres = np.frombuffer(bytes(depth.data), dtype='<f4')
        assert np.nanmin(metres) > SIM.camera.near and np.isnan(metres).any()
        assert info.header.frame_id == depth.header.frame_id == 'camera_0_optical_frame'
        assert info.k[0] == pytest.approx(Camera.views(SIM.camera)[0].focal)
        frames = {t.child_frame_id for m in got['tf'] for t in m.transforms}
        assert {'camera_0_optical_frame', 'camera_1_optical_frame'} <= frames
    finally:
        for sub in subs:
            node.destroy_subscription(sub)


def test_the_node_and_the_in_process_evaluation_detect_alike(harness):
    """harvester_sim_node's first Detection3DArray is the in-process NoiseDetector's frame.

    The same detector model, seed and scene: the same detections, in the same order.
    """
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from vision_msgs.msg import Detection3DArray

    from iprompt_ros.graph import node_argv, spin_until
    from iprompt_ros.ros.vision import from_detection_array

    harness.start('harvester_sim_node', node_argv(
        'iprompt_ros.nodes.harvester_sim_node', scene='c_iii', real_time_factor=1.0,
        detector__source='noise', detector__seed=7, sync__enabled=False))
    got: list = []
    sub = harness.node.create_subscription(
        Detection3DArray, 'detections', got.append,
        QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
    try:
        assert spin_until(harness.executor, lambda: len(got) >= 3, 60.0), len(got)
    finally:
        harness.node.destroy_subscription(sub)
    scene = load_scene('c_iii')
    params = dataclasses.replace(SIM.detector, source='noise')
    model = NoiseDetector(params, 7)
    roots = scene.stem_roots
    frames = [model(Observation(scene.ids, scene.positions, roots, scene.ripe, SIM.fruit.radius,
                                0.1 * k)) for k in range(600)]
    # the node published frames before this subscription matched: find where its stream is
    received = [from_detection_array(m) for m in got[:3]]

    def alike(r, expected) -> bool:
        # fruits hang where the scene put them (to the springs' settling, under 0.1 mm)
        return (r['positions'].shape == expected.positions.shape
                and np.allclose(r['positions'], expected.positions, atol=1e-4)
                and r['ripe'].tolist() == expected.ripe.tolist())

    assert any(all(alike(r, frames[m + k]) for k, r in enumerate(received))
               for m in range(len(frames) - 3)), received[0]['positions']
