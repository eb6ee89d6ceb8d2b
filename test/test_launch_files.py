"""launch/*.py name what exists: executables, parameters each node declares, files, arguments.

The launch packages are not on every machine this runs on, so the files are read, not run: every
``Node(...)`` names an installed executable; every parameter a dict literal sets is one its node
declares; every bundled file joined to ``config`` exists; every ``LaunchConfiguration`` is declared
by a ``DeclareLaunchArgument`` of the file, and every declared argument is used.
"""

import ast
from pathlib import Path

import pytest
from helpers.setup_py import console_scripts

from iprompt_ros.bag.params import RECORDER_NODE
from iprompt_ros.config.arms import robot_arms
from iprompt_ros.config.declarations import ROS_PARAMETERS
from iprompt_ros.config.params import (ALLOCATOR_NODE, PLANNER_NODE, PlannerNodeParams,
                                       PlannerParams, RobotArmsParams)
from iprompt_ros.sim.params import SIM_NODE

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILES = sorted((ROOT / 'launch').glob('*.launch.py'))
DECLARATIONS = {d.node: d for d in (PLANNER_NODE, SIM_NODE, ALLOCATOR_NODE, RECORDER_NODE)}


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and getattr(n.func, 'id', getattr(n.func, 'attr', None)) == name]


def _keyword(call: ast.Call, name: str):
    return next((k.value for k in call.keywords if k.arg == name), None)


def _string_args(calls: list[ast.Call]) -> set[str]:
    return {c.args[0].value for c in calls if c.args and isinstance(c.args[0], ast.Constant)}


def test_the_launch_files_are_the_ones_the_docs_give():
    assert {p.name for p in LAUNCH_FILES} == {'harvester.launch.py', 'two_arms.launch.py',
                                              'planner.launch.py', 'planner_two_arms.launch.py'}


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_nodes_parameters_files_and_arguments_exist(path):
    tree = ast.parse(path.read_text(), str(path))
    nodes = _calls(tree, 'Node')
    assert nodes
    for node in nodes:
        executable = _keyword(node, 'executable').value
        assert executable in console_scripts(), executable
        declared = DECLARATIONS[_keyword(node, 'name').value].names() | set(ROS_PARAMETERS)
        parameters = _keyword(node, 'parameters')
        for item in ast.walk(parameters):
            if isinstance(item, ast.Dict):
                for key in item.keys:
                    if key is not None:           # None: **a dict built above, checked below
                        assert key.value in declared, f'{path.name}: {executable} {key.value}'
    for join in _calls(tree, 'join'):
        if len(join.args) == 2 and getattr(join.args[0], 'id', '') == 'config':
            assert (ROOT / 'config' / join.args[1].value).is_file(), join.args[1].value
    used = _string_args(_calls(tree, 'LaunchConfiguration'))
    declared_arguments = _string_args(_calls(tree, 'DeclareLaunchArgument'))
    assert used == declared_arguments, (used, declared_arguments)


def test_the_arms_overrides_are_planner_node_parameters():
    """The two-arm files pass each arm's planner_overrides() to its planner_node as a dict."""
    robot = RobotArmsParams.default()
    action = PlannerNodeParams.default().action_name
    for arm in robot_arms(robot.arms, PlannerParams.default()):
        overrides = arm.planner_overrides(robot.robot_frame, action)
        assert set(overrides) <= PLANNER_NODE.names(), set(overrides) - PLANNER_NODE.names()


def test_every_launch_file_takes_use_sim_time():
    """As MoveIt's and nav2's: true with a simulation or a bag's clock, false on the robot."""
    for path in LAUNCH_FILES:
        arguments = _string_args(_calls(ast.parse(path.read_text()), 'DeclareLaunchArgument'))
        assert 'use_sim_time' in arguments, path.name
