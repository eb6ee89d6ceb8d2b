"""The RViz and Foxglove configs show what the graphs publish (one arm and two arms).

config/harvester.rviz and config/harvester.foxglove.json are the one-arm views,
config/two_arms.rviz and config/two_arms.foxglove.json the two-arm ones. The graphs run briefly
over DDS, each in its own ROS domain: harvester_sim_node and planner_node for one arm; for two,
harvester_sim_node with ``arms.count`` 2, a planner_node per arm in its namespace and
allocator_node, as ``iprompt-demo --arms 2`` starts them. What they publish (a topic with a
publisher of theirs, and its type and QoS) and the frames of their /tf and /tf_static are read from
the graph, not written down here; then:

* every topic a config subscribes to is one its graph publishes (RViz: of the display's message
  type), and one the recorder records, so the bag holds it;
* every RViz subscription matches its publishers' QoS, and the fruits' and detections' are best
  effort (a camera's sensor-data publisher is best effort, a Reliable subscriber never connects);
* the Foxglove plots are on the messages' receive time: in a bag, its log time, the bag's
  timeline (``headerStamp`` would plot on the publishers' stamps);
* the fixed frame, Foxglove's followTf and grid frames are frames of the graph's tf, and so is
  every link of /robot_description with the viewers' (empty) prefix.
"""

from __future__ import annotations

import dataclasses
import json
import re
import time
from pathlib import Path
from typing import Any, Iterator

import pytest
import yaml

from iprompt_ros.config.arms import robot_arms, robot_topics
from iprompt_ros.config.params import PlannerParams, RobotArmsParams
from iprompt_ros.config.resources import config_path
from iprompt_ros.graph import Harness, free_domain, node_argv

#: The one-arm and the two-arm graph's configs.
VIEWERS = {'one_arm': ('harvester.rviz', 'harvester.foxglove.json'),
           'two_arms': ('two_arms.rviz', 'two_arms.foxglove.json')}
PROBE = 'viewer_probe'
#: The message type each RViz display class subscribes to.
RVIZ_TYPES = {'rviz_default_plugins/RobotModel': 'std_msgs/msg/String',
              'rviz_default_plugins/MarkerArray': 'visualization_msgs/msg/MarkerArray',
              'rviz_default_plugins/PoseArray': 'geometry_msgs/msg/PoseArray'}
ROW = 'rows/short_row'


@dataclasses.dataclass
class Graph:
    """What a graph's nodes publish, seen from a probe node."""

    types: dict[str, set[str]]            # topic: its types, each topic with a publisher of theirs
    publishers: dict[str, list[Any]]      # topic: its publishers (rclpy TopicEndpointInfo)
    frames: set[str]                      # every frame in /tf and /tf_static (parents too)
    description: str                      # the last /robot_description
    arms: list[Any]                       # iprompt_ros.config.arms.RobotArm

    @property
    def topics(self) -> set[str]:
        return set(self.types)


def _arms(count: int) -> list[Any]:
    return robot_arms(dataclasses.replace(RobotArmsParams.default().arms, count=count),
                      PlannerParams.default())


def _start(harness: Harness, count: int) -> list[tuple[str, str, Any]]:
    """Start the graph of ``count`` arms; return its nodes (namespace, name, process)."""
    from iprompt_ros.cli.demo_two_arms import planner_argv

    if count == 1:
        return [('/', 'harvester_sim_node', harness.start('harvester_sim_node', node_argv(
                    'iprompt_ros.nodes.harvester_sim_node', real_time_factor=0.0,
                    scene='fig7b'))),
                ('/', 'planner_node', harness.start('planner_node', node_argv(
                    'iprompt_ros.nodes.planner_node', use_sim_time=True, scene='fig7b')))]
    robot_frame = RobotArmsParams.default().robot_frame
    nodes = [('/', 'harvester_sim_node', harness.start('harvester_sim_node', node_argv(
                 'iprompt_ros.nodes.harvester_sim_node', arms__count=count,
                 real_time_factor=0.0, scene=ROW))),
             ('/', 'allocator_node', harness.start('allocator_node', node_argv(
                 'iprompt_ros.nodes.allocator_node', arms__count=count, use_sim_time=True)))]
    for arm in _arms(count):
        nodes.append((f'/{arm.name}', 'planner_node', harness.start(
            f'planner_{arm.name}', planner_argv(arm, robot_frame, ROW, harness.workdir))))
    return nodes


def _initialised(namespace: str, name: str, process: Any) -> bool:
    """Tell whether the node has logged: each logs its first line once its publishers are made."""
    logger = '.'.join(filter(None, [namespace.strip('/').replace('/', '.'), name]))
    return re.search(rf'\] \[{re.escape(logger)}\]: ', process.text()) is not None


class _Probe:
    """The probe's subscriptions to /tf, /tf_static and /robot_description."""

    def __init__(self, harness: Harness) -> None:
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String
        from tf2_msgs.msg import TFMessage

        from iprompt_ros.ros.robot_model import LATCHED_QOS, TF_QOS

        self.harness = harness
        self.frames: set[str] = set()
        self.static = self.dynamic = False
        self.descriptions: list[str] = []
        latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node = harness.node
        node.create_subscription(TFMessage, '/tf', lambda m: self._on_tf(m, False), TF_QOS)
        node.create_subscription(TFMessage, '/tf_static', lambda m: self._on_tf(m, True), latched)
        node.create_subscription(String, '/robot_description',
                                 lambda m: self.descriptions.append(m.data), LATCHED_QOS)

    def _on_tf(self, message: Any, static: bool) -> None:
        for t in message.transforms:
            self.frames |= {t.header.frame_id, t.child_frame_id}
        if static:
            self.static = True
        else:
            self.dynamic = True

    def published(self) -> tuple[dict[str, set[str]], dict[str, list[Any]]]:
        node = self.harness.node
        types, publishers = {}, {}
        for name, kinds in node.get_topic_names_and_types():
            theirs = [p for p in node.get_publishers_info_by_topic(name) if p.node_name != PROBE]
            if theirs:
                types[name], publishers[name] = set(kinds), theirs
        return types, publishers

    def nodes(self) -> set[tuple[str, str]]:
        return {(ns, name) for name, ns in self.harness.node.get_node_names_and_namespaces()}


def _observe(probe: _Probe, nodes: list[tuple[str, str, Any]], deadline: float,
             quiet: float = 1.5) -> Graph | None:
    """Spin until every node is up, tf and the description came and the topics stand still."""
    last, since = None, time.monotonic()
    while time.monotonic() < deadline:
        probe.harness.spin_for(0.25)
        ready = ({(ns, name) for ns, name, _ in nodes} <= probe.nodes()
                 and all(_initialised(*node) for node in nodes)
                 and probe.static and probe.dynamic and probe.descriptions)
        types, publishers = probe.published()
        if not ready or set(types) != last:
            last, since = set(types) if ready else None, time.monotonic()
        elif time.monotonic() - since >= quiet:
            return Graph(types, publishers, set(probe.frames), probe.descriptions[-1], [])
    return None


@pytest.fixture(scope='module')
def graphs(tmp_path_factory) -> Iterator[dict[str, Graph]]:
    """Both graphs, started at once, each in a ROS domain of its own (localhost discovery)."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        first = free_domain()
        harnesses = {
            'one_arm': Harness(tmp_path_factory.mktemp('one_arm'), domain=first,
                               node_name=PROBE),
            'two_arms': Harness(tmp_path_factory.mktemp('two_arms'),
                                domain=free_domain(exclude=[first]), node_name=PROBE),
        }
        try:
            probes = {key: _Probe(h) for key, h in harnesses.items()}
            counts = {'one_arm': 1, 'two_arms': 2}
            nodes = {key: _start(h, counts[key]) for key, h in harnesses.items()}
            deadline = time.monotonic() + 60.0
            result = {}
            for key, probe in probes.items():
                graph = _observe(probe, nodes[key], deadline)
                assert graph is not None, (
                    f'{key}: the graph did not come up (nodes {sorted(probe.nodes())}, '
                    f'initialised {[n[:2] for n in nodes[key] if _initialised(*n)]}, tf '
                    f'{probe.static}/{probe.dynamic}, description {bool(probe.descriptions)})')
                result[key] = dataclasses.replace(graph, arms=_arms(counts[key]))
            yield result
        finally:
            for h in harnesses.values():
                h.close(echo=True)


# -- reading the configs --------------------------------------------------------------------------

def _rviz(name: str) -> dict[str, Any]:
    return yaml.safe_load(config_path(name).read_text())['Visualization Manager']


def _rviz_displays(displays: list[dict[str, Any]]) -> Iterator[dict[str, Any]]:
    for display in displays:
        yield display
        yield from _rviz_displays(display.get('Displays', []))      # a Group's


def _rviz_subscriptions(name: str) -> list[tuple[str, dict[str, Any]]]:
    """Return each display's (class, topic block) of the RViz config ``name``."""
    found = []
    for display in _rviz_displays(_rviz(name)['Displays']):
        for key in ('Topic', 'Description Topic'):
            if isinstance(display.get(key), dict):
                found.append((display['Class'], display[key]))
    return found


def _message_path_topic(path: str) -> str:
    """Return the topic of a Foxglove message path (``/left_arm/joint_states.position[0]``)."""
    match = re.match(r'/[A-Za-z0-9_/~]+', path)
    assert match, path
    return match.group(0).rstrip('/')


def _foxglove(name: str) -> dict[str, Any]:
    return json.loads(config_path(name).read_text())


def _foxglove_topics(name: str) -> set[str]:
    """Every topic the layout's panels subscribe to.

    The 3D panel's ``publish`` topics are not among them: the panel publishes a clicked point or
    pose there.
    """
    topics = set()
    for panel_id, panel in _foxglove(name)['configById'].items():
        if panel_id.startswith('3D!'):
            topics |= set(panel.get('topics', {}))
            topics |= {layer['topic'] for layer in panel.get('layers', {}).values()
                       if layer.get('sourceType') == 'topic'}
        if 'topicPath' in panel:
            topics.add(_message_path_topic(panel['topicPath']))
        for path in panel.get('paths', []) + [panel.get('xAxisPath') or {}]:
            if path.get('value'):
                topics.add(_message_path_topic(path['value']))
    return topics


def _plots(name: str) -> dict[str, dict[str, Any]]:
    return {k: v for k, v in _foxglove(name)['configById'].items() if k.startswith('Plot!')}


def _rviz_qos(block: dict[str, Any]) -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        depth=int(block['Depth']),
        history={'Keep Last': HistoryPolicy.KEEP_LAST,
                 'Keep All': HistoryPolicy.KEEP_ALL}[block['History Policy']],
        reliability={'Reliable': ReliabilityPolicy.RELIABLE,
                     'Best Effort': ReliabilityPolicy.BEST_EFFORT}[block['Reliability Policy']],
        durability={'Volatile': DurabilityPolicy.VOLATILE,
                    'Transient Local': DurabilityPolicy.TRANSIENT_LOCAL}[
                        block['Durability Policy']])


# -- the tests ------------------------------------------------------------------------------------

@pytest.mark.parametrize('graph_name', sorted(VIEWERS))
def test_every_topic_of_the_configs_is_one_the_graph_publishes_and_the_bag_records(
        graphs, graph_name):
    from iprompt_ros.bag.params import RecorderParams

    graph = graphs[graph_name]
    rviz, foxglove = VIEWERS[graph_name]
    subscriptions = _rviz_subscriptions(rviz)
    rviz_topics = {block['Value'] for _, block in subscriptions}
    foxglove_topics = _foxglove_topics(foxglove)
    assert rviz_topics - graph.topics == set(), f'{rviz}: not published by the {graph_name} graph'
    assert foxglove_topics - graph.topics == set(), (
        f'{foxglove}: not published by the {graph_name} graph')
    for kind, block in subscriptions:
        assert RVIZ_TYPES[kind] in graph.types[block['Value']], (rviz, kind, block['Value'])
    recorded = {'/' + t.lstrip('/') for t in robot_topics(
        graph.arms, list(RecorderParams.default().topics))}
    assert (rviz_topics | foxglove_topics) - recorded == set(), 'not in the bag'
    # each arm's planned path, its reports and its joints are shown
    for arm in graph.arms:
        assert arm.topic('/planned_path') in rviz_topics & foxglove_topics, arm.name
        assert arm.topic('/planner_node/plan_report') in foxglove_topics, arm.name
        assert arm.topic('/joint_states') in foxglove_topics, arm.name
        pick = arm.topic('/pick_report') if arm.name else '/harvester_sim_node/pick_report'
        assert pick in foxglove_topics, arm.name


@pytest.mark.parametrize('graph_name', sorted(VIEWERS))
def test_rviz_subscriptions_match_their_publishers_and_the_fruits_are_best_effort(graphs,
                                                                                  graph_name):
    from rclpy.qos import QoSCompatibility, ReliabilityPolicy, qos_check_compatible

    graph = graphs[graph_name]
    rviz = VIEWERS[graph_name][0]
    sensed = 0
    for _, block in _rviz_subscriptions(rviz):
        topic, qos = block['Value'], _rviz_qos(block)
        if re.search(r'(^|/)(fruits|detections)(/|$)', topic):
            sensed += 1
            assert qos.reliability == ReliabilityPolicy.BEST_EFFORT, (rviz, topic)
        for publisher in graph.publishers.get(topic, []):
            compatible, reason = qos_check_compatible(publisher.qos_profile, qos)
            assert compatible != QoSCompatibility.ERROR, (rviz, topic, reason)
    assert sensed >= 2, f'{rviz}: no fruits shown'


@pytest.mark.parametrize('graph_name', sorted(VIEWERS))
def test_the_foxglove_plots_are_on_the_bags_timeline(graph_name):
    """Plot on receiveTime, a bag's log time (Foxglove's MCAP reader: receiveTime = logTime)."""
    foxglove = VIEWERS[graph_name][1]
    plots = _plots(foxglove)
    assert plots, foxglove
    for panel_id, plot in plots.items():
        assert plot['xAxisVal'] == 'timestamp', (foxglove, panel_id)
        assert plot['paths'], (foxglove, panel_id)
        for path in plot['paths']:
            assert path['timestampMethod'] == 'receiveTime', (foxglove, panel_id, path['value'])


def test_the_two_arm_layout_plots_each_arms_joints():
    arms = _arms(2)
    plotted = [{_message_path_topic(p['value']) for p in plot['paths']}
               for plot in _plots(VIEWERS['two_arms'][1]).values()]
    assert sorted(plotted, key=sorted) == sorted([{arm.topic('/joint_states')} for arm in arms],
                                                 key=sorted)


@pytest.mark.parametrize('graph_name', sorted(VIEWERS))
def test_the_viewers_frames_are_frames_of_the_graphs_tf(graphs, graph_name):
    from iprompt_ros.sim.frames import urdf_joints

    graph = graphs[graph_name]
    rviz, foxglove = VIEWERS[graph_name]
    config = _rviz(rviz)
    assert config['Global Options']['Fixed Frame'] in graph.frames, (rviz, sorted(graph.frames))
    joints = urdf_joints(graph.description)
    links = {j.parent for j in joints} | {j.child for j in joints}
    for display in _rviz_displays(config['Displays']):
        if display['Class'] == 'rviz_default_plugins/RobotModel':
            prefix = display.get('TF Prefix', '')
            assert {prefix + link for link in links} <= graph.frames, (rviz, prefix)
    for panel_id, panel in _foxglove(foxglove)['configById'].items():
        if not panel_id.startswith('3D!'):
            continue
        assert panel['followTf'] in graph.frames, (foxglove, panel['followTf'])
        for layer in panel['layers'].values():
            if 'frameId' in layer:
                assert layer['frameId'] in graph.frames, (foxglove, layer['frameId'])
            if layer['layerId'] == 'foxglove.Urdf':
                prefix = layer.get('framePrefix', '')
                assert {prefix + link for link in links} <= graph.frames, (foxglove, prefix)
    for arm in graph.arms:                     # each arm's base frame: its planned path's
        assert arm.frame_id in graph.frames, arm.frame_id


def test_every_viewer_config_is_installed():
    """setup.py installs config/*.rviz and config/*.foxglove.json to share/iprompt_ros/config."""
    setup = (Path(__file__).resolve().parents[1] / 'setup.py').read_text()
    for name in (n for pair in VIEWERS.values() for n in pair):
        pattern = '*.rviz' if name.endswith('.rviz') else '*.foxglove.json'
        assert Path(name).match(pattern) and f"share('config', '{pattern}')" in setup, name
