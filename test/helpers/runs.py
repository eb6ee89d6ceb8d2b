"""A run recorded the way ``iprompt-demo`` records one, and what a subscriber saw of it live."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence


@dataclass
class Run:
    """A recorded run and what a subscriber saw of it live, in arrival order.

    Each entry is ``('plan', report)``, ``('status', GoalStatusArray)`` or ``('pick', report)``.
    """

    bag: Path
    events: list[tuple[str, Any]]

    @property
    def picks(self) -> list[Any]:
        return [message for kind, message in self.events if kind == 'pick']


def record_run(
    work: Path, scenes: Sequence[str] = ('c_iv', 'fig7b'), real_time_factor: float = 2.0
) -> Run:
    """Return what ``iprompt-demo`` does, except that the picking waits for the recorder.

    The demo runs simulation, planner and recorder processes and picks every ripe fruit of each
    scene through the action; here the picking waits until the recorder records every topic.

    The demo starts picking as soon as the simulation answers; its recorder, which subscribes to a
    topic only once it has discovered a publisher, can then miss the first picks or (at
    real_time_factor 0, the demo's default) the whole run. At 2x real time the recorder also keeps
    up with /clock to the end.
    """
    from iprompt_ros.config.resources import config_path
    from iprompt_ros.graph import GraphError, Harness, HarvesterClient, node_argv
    from iprompt_ros.nodes.run_recorder_node import DEFAULT_TOPICS
    from iprompt_ros.planning.scene import Scene

    output = work / 'run'
    commands = {
        'harvester_sim_node': dict(scene=scenes[0], real_time_factor=real_time_factor),
        'planner_node': dict(use_sim_time=True),
        'run_recorder_node': dict(use_sim_time=True, output=output),
    }
    graph = Harness(work, node_name='harvest')
    started = {
        name: graph.start(name, node_argv(f'iprompt_ros.nodes.{name}', **parameters), cwd=work)
        for name, parameters in commands.items()
    }
    client = HarvesterClient(graph.node, graph.executor, goal_status=True)
    wanted = ['/' + t.lstrip('/') for t in DEFAULT_TOPICS]

    def logs() -> str:
        return '\n'.join(process.tail(60) for process in graph.processes)

    def wait(condition, seconds: float, what: str) -> None:
        if not client.wait(condition, seconds):
            raise AssertionError(f'timed out waiting for {what}\n{logs()}')

    try:
        # a graph wait: the clock stands still until the recorder records every topic
        if not client.wait_graph(
                lambda: all(f'recording {t} (' in started['run_recorder_node'].text()
                            for t in wanted), 90):
            raise AssertionError(f'timed out waiting for the recorder to record every topic\n'
                                 f'{logs()}')
        for name in scenes:
            try:
                # as the demo: load it into both nodes (the planner labels its plans), pick every
                # fruit
                if not client.load_scene(name, plans=2, timeout=60, call_timeout=60):
                    raise AssertionError(
                        f'timed out waiting for plans on the {name} detections\n{logs()}'
                    )
                picks = len(client.pick_reports)
                answer = client.pick_all(60)
            except GraphError as exc:
                raise AssertionError(f'{exc}\n{logs()}') from None
            assert answer.success, answer.message
            ripe = len(Scene.from_yaml(config_path('scenes', f'{name}.yaml')).ripe_ids)
            wait(lambda: len(client.pick_reports) >= picks + ripe, 120, f'the picks of {name}')
        client.wait(lambda: False, 1.0)              # the recorder takes in the last messages
    finally:
        graph.close(grace=20.0)
    (directory,) = output.iterdir()
    return Run(directory, client.events)
