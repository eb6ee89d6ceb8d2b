"""config/ros2_control/: the lab's controller matches the URDF, the planner and the simulation.

planner_node talks to joint_trajectory_controller through its FollowJointTrajectory action; the
example must name the same joints, in the URDF's order and limits, and the controller the
planner's default action reaches, with the simulation's tolerances.
"""

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import yaml

from iprompt_ros.config.params import PlannerNodeParams, PlannerParams
from iprompt_ros.planning.kinematics import ScaraKinematics
from iprompt_ros.sim.params import SIM_NODE

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / 'config' / 'ros2_control'


def _urdf_joints() -> list[ET.Element]:
    robot = ET.parse(ROOT / 'urdf' / 'thorvald_scara.urdf').getroot()
    return [j for j in robot.iter('joint') if j.get('type') != 'fixed']


def _description() -> ET.Element:
    return ET.parse(FOLDER / 'scara.ros2_control.xml').getroot()


def _controllers() -> dict:
    return yaml.safe_load((FOLDER / 'controllers.yaml').read_text())


def test_the_description_has_the_urdfs_joints_limits_and_the_planners_home():
    arm = PlannerParams.default().arm
    joints = _description().findall('joint')
    assert [j.get('name') for j in joints] == [j.get('name') for j in _urdf_joints()] \
        == list(arm.joint_names)
    home = ScaraKinematics(arm).inverse(np.asarray(arm.home_position))[0]
    for k, (joint, urdf) in enumerate(zip(joints, _urdf_joints())):
        command = joint.find('command_interface')
        limits = {p.get('name'): float(p.text) for p in command.findall('param')}
        limit = urdf.find('limit')
        assert math.isclose(limits['min'], float(limit.get('lower')), abs_tol=1e-9)
        assert math.isclose(limits['max'], float(limit.get('upper')), abs_tol=1e-9)
        assert math.isclose(limits['min'], arm.position_min[k], abs_tol=1e-9)
        assert math.isclose(limits['max'], arm.position_max[k], abs_tol=1e-9)
        states = joint.findall('state_interface')
        assert [s.get('name') for s in states] == ['position', 'velocity']
        assert math.isclose(float(states[0].find('param').text), home[k], abs_tol=1e-3)


def test_the_controller_is_the_one_the_planner_and_the_simulation_name():
    manager = _controllers()['controller_manager']['ros__parameters']
    sim = SIM_NODE.defaults()
    name = sim['controller_name']
    assert manager[name]['type'] == 'joint_trajectory_controller/JointTrajectoryController'
    assert manager['joint_state_broadcaster']['type'] == \
        'joint_state_broadcaster/JointStateBroadcaster'
    assert PlannerNodeParams.default().action_name == f'/{name}/follow_joint_trajectory'
    assert math.isclose(manager['update_rate'], 1.0 / sim['physics.time_step'], rel_tol=1e-9)
    controller = _controllers()[name]['ros__parameters']
    joints = list(PlannerParams.default().arm.joint_names)
    assert controller['joints'] == joints
    interfaces = _description().findall('joint')[0]
    assert set(controller['command_interfaces']) <= {
        c.get('name') for c in interfaces.findall('command_interface')}
    assert controller['state_interfaces'] == [
        s.get('name') for s in interfaces.findall('state_interface')]
    constraints = controller['constraints']
    assert constraints['stopped_velocity_tolerance'] == sim['stopped_velocity_tolerance']
    assert constraints['goal_time'] == sim['default_goal_time_tolerance']
    for k, joint in enumerate(joints):
        assert constraints[joint] == {'trajectory': sim['default_path_tolerance'][k],
                                      'goal': sim['default_goal_tolerance'][k]}


def test_the_example_is_installed_where_ros2_looks():
    share = ROOT / 'install' / 'iprompt_ros' / 'share' / 'iprompt_ros' / 'config' / 'ros2_control'
    assert sorted(p.name for p in share.iterdir()) == sorted(p.name for p in FOLDER.iterdir())
