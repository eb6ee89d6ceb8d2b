"""The main job end to end over DDS: simulation, planner and recorder processes pick C_IV and Fig. 7b
through the FollowJointTrajectory action; every pushed neighbour is touched by Table I's criterion."""

import subprocess
import sys

from iprompt_ros.recording.bag import bag_info


def test_demo_picks_c_iv_and_fig7b_and_records(ros_env, tmp_path):
    output = tmp_path / 'run'
    run = subprocess.run([sys.executable, '-m', 'iprompt_ros.tools.demo', '--scenes', 'c_iv,fig7b',
                          '--output', str(output)], env=ros_env, capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stdout + run.stderr
    rows = {line.split('|')[1].strip(): line for line in run.stdout.splitlines()
            if line.startswith('| c_iv') or line.startswith('| fig7b')}
    assert set(rows) == {'c_iv', 'fig7b'}
    for name, line in rows.items():
        cells = [c.strip() for c in line.split('|')[1:-1]]
        scene, target, picked, pushed, _, neighbours, plan_ms, execution = cells
        assert picked == 'yes', line
        assert pushed != '-', line
        for fruit in [word for word in pushed.split() if not word.startswith('v')]:
            assert f'{fruit}:' in neighbours and 'contact' in neighbours.split(f'{fruit}:')[1].split(',')[0], line
        assert 0 < float(plan_ms) < 50 and float(execution) > 0.5
    assert rows['fig7b'].count(' v1') == 2            # one occluder each side, pushed along the row
    bag = run.stdout.split('recorded in ')[1].strip()
    assert bag.startswith(str(output))
    info = bag_info(bag)
    assert info.message_count > 0
