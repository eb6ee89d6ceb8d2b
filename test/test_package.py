"""The package as ROS 2 users get it: the colcon install layout, ros2run's way of finding executables,
and a numeric core that imports no ROS."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / 'install' / 'iprompt_ros'
EXECUTABLES = ['iprompt-plan', 'iprompt-demo', 'iprompt-bag', 'iprompt-replay', 'iprompt-report', 'iprompt-evaluate',
               'planner_node', 'harvester_sim_node', 'run_recorder_node']


def test_package_xml_declares_its_dependencies():
    text = (ROOT / 'package.xml').read_text()
    assert '<package format="3">' in text and '<build_type>ament_python</build_type>' in text
    for key in ('rclpy', 'python3-numpy', 'python3-scipy', 'python3-yaml', 'geometry_msgs', 'trajectory_msgs',
                'control_msgs', 'iprompt_msgs', 'tf2_msgs', 'python3-pytest', 'python3-hypothesis'):
        assert f'>{key}<' in text, key


@pytest.mark.skipif(not INSTALL.is_dir(), reason='no colcon install (run make setup)')
class TestInstalledLayout:
    def test_ament_index_marker_and_share(self):
        assert (INSTALL / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'iprompt_ros').is_file()
        assert (INSTALL / 'share' / 'iprompt_ros' / 'package.xml').is_file()
        assert (INSTALL / 'share' / 'iprompt_ros' / 'config' / 'planner.yaml').is_file()
        scenes = list((INSTALL / 'share' / 'iprompt_ros' / 'config' / 'scenes').glob('*.yaml'))
        assert len(scenes) == 12

    @pytest.mark.parametrize('name', EXECUTABLES)
    def test_executables_where_ros2_run_looks(self, name):
        exe = INSTALL / 'lib' / 'iprompt_ros' / name
        assert exe.is_file() and os.access(exe, os.X_OK)

    def test_found_the_ros2run_way_and_runs(self):
        # ros2run: get_package_prefix(pkg) from the ament index, then an executable of that basename
        # anywhere under <prefix>/lib/<pkg>.
        env = {**os.environ, 'AMENT_PREFIX_PATH': str(INSTALL)}
        script = ('from ament_index_python.packages import get_package_prefix; import os, sys; '
                  'p = os.path.join(get_package_prefix("iprompt_ros"), "lib", "iprompt_ros"); '
                  'print([os.path.join(r, f) for r, _, fs in os.walk(p) for f in fs if f == sys.argv[1]][0])')
        found = subprocess.run([sys.executable, '-c', script, 'iprompt-plan'], env=env, capture_output=True,
                               text=True, check=True, timeout=60).stdout.strip()
        scene = INSTALL / 'share' / 'iprompt_ros' / 'config' / 'scenes' / 'c_iv.yaml'
        # run it from the install alone: not from this source tree
        env['PYTHONPATH'] = str(next((INSTALL / 'lib').glob('python3*/site-packages')))
        run = subprocess.run([found, str(scene), '--target', 'target', '--json'], env=env, cwd='/',
                             capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stderr
        data = json.loads(run.stdout)
        assert data['target'] == 'target' and data['pushes'][0]['fruit_id'] == 'n1'


def test_numeric_core_imports_no_ros():
    code = ('import sys; import iprompt_ros.planner, iprompt_ros.promp, iprompt_ros.sip, '
            'iprompt_ros.kinematics, iprompt_ros.scene, iprompt_ros.clusters, iprompt_ros.demonstrations; '
            'bad = sorted(m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "rosidl_runtime_py", "geometry_msgs", "trajectory_msgs", "pybullet")); print(bad)')
    out = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True, text=True, check=True,
                         timeout=60).stdout.strip()
    assert out == '[]'


@pytest.mark.skipif(not INSTALL.is_dir(), reason='no colcon install (run make setup)')
def test_installed_planner_node_starts_and_answers(spawn, ros_context, ros_env):
    """The planner_node executable of the install, found as ros2run finds it, joins the graph and serves."""
    from std_srvs.srv import Trigger
    import rclpy

    exe = INSTALL / 'lib' / 'iprompt_ros' / 'planner_node'
    assert exe.is_file() and os.access(exe, os.X_OK)
    site = next((INSTALL / 'lib').glob('python3*/site-packages'))
    spawn([str(exe)], extra_env={'PYTHONPATH': str(site), 'AMENT_PREFIX_PATH': str(INSTALL)})
    node = rclpy.create_node('installed_probe', context=ros_context)
    try:
        client = node.create_client(Trigger, 'planner_node/pick_next')
        assert client.wait_for_service(timeout_sec=30.0), 'installed planner_node never offered its service'
        future = client.call_async(Trigger.Request())
        executor = rclpy.executors.SingleThreadedExecutor(context=ros_context)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        answer = future.result()
        assert answer is not None and not answer.success and answer.message == 'no detections yet'
        executor.shutdown()
    finally:
        node.destroy_node()
