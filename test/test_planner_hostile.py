"""Hostile input at planner_node, round two (issue 10): real planner_node processes over DDS.

One test per class that killed, blocked or misled the node: a legal JointState without positions;
in-range parameter sets that made the linear algebra singular or the next plan allocate 160 GB; an
error inside any callback; a wait for the action server on the executor's only thread; run-time
changes without effect; pick_next between the picks of pick_all; a pick that did not succeed logged
as SUCCESSFUL. Then the fuzz of bench/hostile_planner.py at CI size (joint states, parameter sets,
service races); ``bench/hardening.py --only hostile_planner`` runs it at full size.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402
from control_msgs.action import FollowJointTrajectory  # noqa: E402
from helpers.planner import Client, fig7b_detections  # noqa: E402
from rcl_interfaces.srv import SetParameters, SetParametersAtomically  # noqa: E402
from rclpy.action import ActionServer  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from iprompt_ros.graph import spin_until  # noqa: E402
from iprompt_ros.testing import hostile_planner  # noqa: E402

ARM = ('scara_z_joint', 'scara_shoulder_joint', 'scara_elbow_joint')
ACTION = '/scara_arm_controller/follow_joint_trajectory'


def start(spawn, ros_context, *parameters: str):
    """Return a planner_node process and a client matched with it both ways.

    Its detection subscriptions are best effort, and what is sent before the planner has matched
    the client is lost (a plan came back).
    """
    argv = [sys.executable, '-m', 'iprompt_ros.nodes.planner_node']
    if parameters:
        argv += ['--ros-args', *[a for p in parameters for a in ('-p', p)]]
    process = spawn(argv)
    client = Client(ros_context)
    client.wait_for_planner()
    if 'plan_on_detections:=false' not in parameters:
        ripe, unripe, _ = fig7b_detections()
        assert client.plan_for(ripe, unripe) is not None, 'the planner never planned'
    return client, process


def until_said(client: Client, ripe, unripe, text: str, log: Path, timeout: float = 10.0) -> bool:
    """Publish the pair (stamps as they are) every 0.5 s until ``text`` is in the log.

    Best effort: returns whether it was said within ``timeout``.
    """
    def publish_and_wait() -> None:
        client.ripe.publish(ripe)
        client.unripe.publish(unripe)
        client.wait(lambda: text in log.read_text(), 0.5)

    return spin_until(
        None, lambda: text in log.read_text(), timeout, period=0.0, between=publish_and_wait
    )


def pick_on(client: Client, ripe, unripe, tries: int = 10):
    """pick_next after sending the pair, sent again while the planner has no detections.

    Best effort: after ``tries`` sends, the last answer is returned whatever it says.
    """
    for _ in range(tries):
        client.send(ripe, unripe)
        client.wait(lambda: False, 0.3)
        answer = client.call(Trigger, 'planner_node/pick_next', Trigger.Request())
        if not answer.message.startswith('no detections yet'):
            return answer
    return answer


def log_of(tmp_path: Path) -> Path:
    return tmp_path / 'process0.log'


def plan_for(client: Client, ripe, unripe, tries: int = 3):
    """Return a plan report for the pair, sent again if the first went before DDS had matched.

    The pair sent again has fresh stamps.
    """
    for _ in range(tries):
        report = client.plan_for(ripe, unripe, timeout=3.0)
        if report is not None:
            return report
    return None


def atomically(client: Client, **changes):
    request = SetParametersAtomically.Request(
        parameters=[
            Parameter(name.replace('__', '.'), value=value).to_parameter_msg()
            for name, value in changes.items()
        ]
    )
    return client.call(
        SetParametersAtomically, 'planner_node/set_parameters_atomically', request
    ).result


def test_a_joint_state_without_positions_does_not_kill_the_planner(spawn, ros_context, tmp_path):
    client, process = start(spawn, ros_context)
    states = client.node.create_publisher(JointState, 'joint_states', 10)
    assert client.wait(lambda: states.get_subscription_count() > 0, 10.0)
    ripe, unripe, _ = fig7b_detections()
    for position in ([], [0.1, 1.0]):                # a velocity-only driver; a short array
        for _ in range(20):
            states.publish(JointState(name=list(ARM), position=position, velocity=[0.0, 0.1, 0.1]))
        client.wait(lambda: False, 0.3)
        # today: IndexError out of rclpy.spin, exit code 1
        report = plan_for(client, ripe, unripe)
        assert process.poll() is None, 'planner_node died on a JointState without positions'
        assert report is not None, 'no plan after the JointState'
    assert report.joint_states_refused >= 2                      # (depth 1: most were superseded)
    text = log_of(tmp_path).read_text()
    assert (
        'joint_states refused: 3 joint name(s) but 0 position(s) (a velocity-only driver?)' in text
    )
    assert text.count('joint_states refused') <= 2, 'refusals are not throttled'
    assert 'starting from the last target' in text


def test_in_range_parameters_that_would_break_the_planner_are_refused(spawn, ros_context):
    client, process = start(spawn, ros_context)
    ripe, unripe, _ = fig7b_detections()
    # each value inside its declared range; together: singular (LinAlgError in the callback, today)
    answer = atomically(
        client,
        promp__regularisation=0.0,
        promp__mp1_width=1e-6,
        promp__mp1_n_basis=50,
        promp__n_steps=10,
    )
    assert not answer.successful and 'LinAlgError' in answer.reason
    # accepted today, then the next plan asks for 160 GB
    began = time.monotonic()
    answer = atomically(client, promp__n_steps=100_000)
    assert (
        not answer.successful
        and 'MiB of arrays' in answer.reason
        and time.monotonic() - began < 5.0
    )
    # planned centimetres off its via-points, reported OK today
    answer = atomically(client, promp__desired_variance=1e-14, promp__push_variance=1e-14,
                        promp__weight_prior_variance=0.0)
    assert not answer.successful and 'beyond plan_tolerance' in answer.reason
    # ... unless the tolerance is raised in the same set: the paper's five MP2 basis functions
    # through the seven via-points of its two pushes on Fig. 7b (passing n1, n2 needs only five)
    answer = atomically(
        client, promp__mp2_grow_basis=False, sip__strategy='paper', plan_tolerance=0.05
    )
    assert answer.successful, answer.reason
    assert process.poll() is None
    report = plan_for(client, ripe, unripe)
    assert (
        max(v.executed_error for v in report.via_points) > 2e-3 and report.parameters_refused == 3
    )
    assert all(v.executed_error >= v.error for v in report.via_points)
    # a plan beyond the tolerance is refused, not published
    answer = atomically(client, plan_tolerance=0.002)
    assert not answer.successful and 'reference scene fig7b' in answer.reason


def test_changes_without_effect_are_refused_read_only(spawn, ros_context):
    client, _ = start(spawn, ros_context)
    for name, value in (('action_name', '/elsewhere'), ('arm.home_position', [0.0, 0.3, 0.1])):
        request = SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()]
        )
        answer = client.call(SetParameters, 'planner_node/set_parameters', request).results[0]
        assert not answer.successful and 'read-only' in answer.reason, name
    # and the wait for the action server has a bounded range
    request = SetParameters.Request(
        parameters=[Parameter('server_timeout', value=1e6).to_parameter_msg()]
    )
    assert (
        not client.call(SetParameters, 'planner_node/set_parameters', request)
        .results[0]
        .successful
    )


def test_waiting_for_the_action_server_blocks_nothing(spawn, ros_context):
    client, process = start(spawn, ros_context, 'server_timeout:=4.0')
    ripe, unripe, _ = fig7b_detections()
    assert plan_for(client, ripe, unripe) is not None
    pick = client.node.create_client(Trigger, 'planner_node/pick_next')
    assert pick.wait_for_service(timeout_sec=10.0)
    asked = time.monotonic()
    # no action server: it waits server_timeout
    future = pick.call_async(Trigger.Request())
    client.wait(lambda: False, 0.3)
    # meanwhile the node plans (today: its only thread sat in wait_for_server) and refuses a second
    # pick
    began = time.monotonic()
    assert (
        client.plan_for(ripe, unripe, timeout=3.0) is not None and time.monotonic() - began < 2.0
    )
    second = client.call(Trigger, 'planner_node/pick_all', Trigger.Request())
    assert not second.success and 'in progress' in second.message
    assert client.wait(future.done, 10.0)
    assert not future.result().success and 'is not available' in future.result().message
    assert 3.5 < time.monotonic() - asked < 8.0 and process.poll() is None


def test_an_error_in_any_callback_is_caught_counted_and_answered(ros_context, monkeypatch):
    from iprompt_ros.nodes import planner_node as module
    from iprompt_ros.ros import parameter_changes

    node = module.PlannerNode(context=ros_context)
    client = Client(ros_context)
    client.executor.add_node(node)
    try:
        ripe, unripe, _ = fig7b_detections()
        assert client.plan_for(ripe, unripe) is not None

        def boom(*args, **kwargs):
            raise RuntimeError('injected')
        # inside a subscription
        monkeypatch.setattr(node._planner, 'plan', boom)
        client.send(ripe, unripe)
        assert client.wait(lambda: node.callback_errors == 1, 10.0)           # spin did not raise
        monkeypatch.setattr(node, 'set_parameters', boom)                     # inside a service
        answer = client.call(SetBool, 'planner_node/set_pushing', SetBool.Request(data=False))
        assert (
            not answer.success
            and 'internal error, nothing done: RuntimeError: injected' in answer.message
        )
        # inside the parameter check
        monkeypatch.setattr(parameter_changes, 'build_planner', boom)
        request = SetParameters.Request(
            parameters=[Parameter('sip.cluster_radius', value=0.06).to_parameter_msg()]
        )
        answer = client.call(SetParameters, 'planner_node/set_parameters', request).results[0]
        assert not answer.successful and 'nothing changed: RuntimeError: injected' in answer.reason
        assert node.get_parameter('sip.cluster_radius').value == 0.05
        monkeypatch.undo()
        report = client.plan_for(ripe, unripe)                                # and it still serves
        assert report.callback_errors == 3 and node.callback_errors == 3
    finally:
        client.executor.remove_node(node)
        client.close()
        node.destroy_node()


class Controller:
    """The action server side of a pick, in the test's process.

    It answers every goal as ``outcome`` says.
    """

    def __init__(self, client: Client) -> None:
        self.goals = 0
        self.outcome = 'abort'
        self.server = ActionServer(client.node, FollowJointTrajectory, ACTION, self._execute)

    def _execute(self, handle):
        self.goals += 1
        getattr(handle, 'succeed' if self.outcome == 'succeed' else 'abort')()
        # error_code SUCCESSFUL with an aborted goal: the trajectory was not executed through
        return FollowJointTrajectory.Result(error_code=0, error_string='stopped')


def test_picks_serialise_on_fresh_detections_and_an_unsuccessful_one_is_never_successful(
        spawn, ros_context, tmp_path):
    # The controller here answers from the test's executor, which a loaded machine can keep from
    # spinning for over a second: with the default feedback_timeout (1 s) a clean-clone run beside
    # two busy loops ended the pick CONTROLLER_LOST before the abort came. The abort is under test.
    client, process = start(
        spawn, ros_context, 'detections_timeout:=1.0', 'plan_on_detections:=false',
        'feedback_timeout:=30.0'
    )
    controller = Controller(client)
    ripe, unripe, _ = fig7b_detections()
    answer = pick_on(client, ripe, unripe)
    assert answer.success, answer.message
    assert client.wait(lambda: 'pick of ripe_0:' in log_of(tmp_path).read_text(), 10.0)
    text = log_of(tmp_path).read_text()
    assert (
        'pick of ripe_0: ABORTED (error_code SUCCESSFUL) stopped' in text
        and 'ripe_0: SUCCESSFUL' not in text
    )
    # the pick has ended: detections from before it are no ground for the next one (they waited out
    # the timeout, never planned) ...
    ended = client.node.get_clock().now().nanoseconds * 1e-9
    old = Time(sec=int(ended - 0.5), nanosec=0)
    ripe.header.stamp = unripe.header.stamp = old
    for _ in range(3):
        client.ripe.publish(ripe)
        client.unripe.publish(unripe)
    answer = client.call(Trigger, 'planner_node/pick_next', Trigger.Request())
    assert (
        not answer.success and 'no detections stamped after the last pick ended' in answer.message
    )
    assert controller.goals == 1
    # ... detections taken after it are
    controller.outcome = 'succeed'
    for _ in range(2):
        client.send(ripe, unripe)
        client.wait(lambda: False, 0.1)
    answer = client.call(Trigger, 'planner_node/pick_next', Trigger.Request())
    assert answer.success, answer.message
    assert client.wait(
        lambda: 'pick of ripe_0: SUCCESSFUL stopped' in log_of(tmp_path).read_text(), 10.0
    )
    assert controller.goals == 2 and process.poll() is None


def test_stale_future_and_impossible_detections_are_refused(spawn, ros_context, tmp_path):
    client, process = start(spawn, ros_context)
    ripe, unripe, _ = fig7b_detections()
    now = client.node.get_clock().now().nanoseconds * 1e-9
    cases = {'a century old': (now - 3.15e9, 'old, beyond max_detection_age'),
             'from the future': (now + 60.0, 'in the future of the clock')}

    for name, (stamp, reason) in cases.items():
        ripe.header.stamp = unripe.header.stamp = Time(sec=int(stamp), nanosec=0)
        assert until_said(client, ripe, unripe, reason, log_of(tmp_path)), name
        assert not client.planned_on(ripe.header.stamp), f'{name} was planned'
    # the same place
    inside = type(unripe)(header=unripe.header, poses=[ripe.poses[0], *unripe.poses[1:]])
    ripe.header.stamp = inside.header.stamp = client.node.get_clock().now().to_msg()
    assert until_said(
        client, ripe, inside, 'mm apart: fruits of radius up to 15.0 mm', log_of(tmp_path)
    )
    assert not client.planned_on(ripe.header.stamp) and process.poll() is None
    assert plan_for(client, ripe, unripe) is not None


# -- the fuzz at CI size --------------------------------------------------------------------------
def test_fuzz_malformed_joint_states(harness):
    result = hostile_planner.hostile_joint_states(harness, count=30, seed=1)
    print(result.summary())
    assert not result.problems, result.summary()


def test_fuzz_parameter_sets_within_their_ranges(harness):
    result = hostile_planner.parameter_fuzz(harness, count=12, seed=1)
    print(result.summary())
    assert not result.problems, result.summary()
    assert (
        result.figures['accepted'] > 0 and result.figures['refused with a reason'] > 0
    ), result.summary()


def test_fuzz_pick_next_during_pick_all(harness):
    result = hostile_planner.pick_races(harness, storms=1)
    print(result.summary())
    assert not result.problems, result.summary()
    assert result.figures["pick_next calls during pick_all"] > 0, result.summary()
