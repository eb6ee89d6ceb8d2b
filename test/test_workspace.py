"""The README's Jazzy workspace: plain `colcon build` and rosdep find both packages.

The commands are the README's own (its "On a real ROS 2 Jazzy install" block, up to sourcing ROS),
run in a temporary home, with the clone made from this repository. colcon's own package discovery
(`colcon list` from the workspace root, whose default base path is what `colcon build` crawls) and
catkin_pkg's find_packages on ``src`` (what `rosdep install --from-paths src` uses) must find
iprompt_ros and iprompt_msgs, and none of the fallback copies of interfaces/. Without the README's
link they would miss iprompt_msgs: both stop descending at a package.xml.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from pathlib import Path

from helpers.optional import require

ROOT = Path(__file__).resolve().parents[1]
BOTH = {'iprompt_ros', 'iprompt_msgs'}
#: What the README runs once the workspace is laid out: nothing there may name a base path.
BUILD = ('rosdep install --from-paths src --ignore-src -y', 'colcon build')


def readme_commands() -> list[str]:
    """Return the README's real-install commands, one a line (continued lines joined)."""
    text = (ROOT / 'README.md').read_text()
    section = text[text.index('## On a real ROS 2 Jazzy install'):]
    block = section[section.index('```\n') + 4:]
    block = block[:block.index('```')]
    return block.replace('\\\n', ' ').splitlines()


def lay_out(home: Path, commands: list[str]) -> Path:
    """Run the commands before ``source /opt/ros/...`` with ``~`` at ``home``; return ``~/ws``."""
    steps = commands[:next(i for i, c in enumerate(commands) if c.startswith('source '))]
    # a clone of this repository (git clone of a local path: no network), or, outside a git
    # tree, a link to it: both tools follow links as they follow folders
    clone = (f'git clone -q {shlex.quote(str(ROOT))}' if (ROOT / '.git').exists()
             else f'ln -s {shlex.quote(str(ROOT))}')
    script = '\n'.join(steps).replace('git clone <this repository>', clone)
    assert clone in script, steps
    env = {**os.environ, 'HOME': str(home), 'GIT_CONFIG_NOSYSTEM': '1'}
    done = subprocess.run(['bash', '-euo', 'pipefail', '-c', script], cwd=home, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f'{script}\n{done.stdout}{done.stderr}'
    return home / 'ws'


def colcon_finds(workspace: Path) -> set[str]:
    """Return the packages colcon discovers from the workspace root, as `colcon build` does."""
    require('colcon_core')
    # no user defaults (~/.colcon) may add base paths: a plain `colcon build` is what is asked
    env = {**os.environ, 'COLCON_HOME': str(workspace / '.colcon_home')}
    env.pop('COLCON_DEFAULTS_FILE', None)
    done = subprocess.run([sys.executable, '-m', 'colcon', '--log-base', os.devnull, 'list',
                           '--names-only'], cwd=workspace, env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    return set(done.stdout.split())


def rosdep_finds(workspace: Path) -> set[str]:
    """Return the packages `rosdep install --from-paths src` takes (catkin_pkg's discovery)."""
    packages = require('catkin_pkg.packages')
    found = packages.find_packages(str(workspace / 'src'))
    assert set(packages.find_package_paths(str(workspace / 'src'))) == set(found)
    return {package.name for package in found.values()}


def test_the_readme_builds_without_base_paths():
    commands = readme_commands()
    for line in BUILD:
        assert line in commands, (line, commands)
    assert not [c for c in commands if '--base-paths' in c], commands


def test_colcon_and_rosdep_find_both_packages_in_the_readme_workspace(tmp_path):
    # packages both tools would take, and build over apt's, were they to descend into the clone
    assert all((ROOT / 'interfaces' / name / 'package.xml').is_file()
               for name in ('control_msgs', 'tf2_msgs', 'vision_msgs'))
    workspace = lay_out(tmp_path, readme_commands())
    assert (workspace / 'src' / 'iprompt_ros' / 'package.xml').is_file()
    assert colcon_finds(workspace) == BOTH
    assert rosdep_finds(workspace) == BOTH


def test_without_the_link_both_miss_iprompt_msgs(tmp_path):
    """The clone alone: both tools stop at its package.xml, as before the README's link."""
    commands = [c for c in readme_commands() if 'ln -s' not in c]
    workspace = lay_out(tmp_path, commands)
    assert colcon_finds(workspace) == {'iprompt_ros'}
    assert rosdep_finds(workspace) == {'iprompt_ros'}
