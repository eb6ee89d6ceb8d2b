"""The package as ROS 2 users get it.

The tests cover the colcon install layout, ros2run's way of finding executables, and a numeric core
that imports no ROS.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.imports import imported_modules as _imported_modules
from helpers.setup_py import console_scripts

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / 'install' / 'iprompt_ros'
EXECUTABLES = [
    'iprompt-plan',
    'iprompt-demo',
    'iprompt-bag',
    'iprompt-replay',
    'iprompt-report',
    'iprompt-evaluate',
    'planner_node',
    'harvester_sim_node',
    'run_recorder_node',
    'allocator_node',
]


#: Python modules that are not ROS packages -> their rosdep key (checked against rosdistro's
#: rosdep/python.yaml), or None for a module rosdistro has no key for, with the reason in PIP_ONLY.
PYTHON_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'tqdm': 'python3-tqdm',
    'pybullet': 'python3-pybullet-pip',
    'mcap': 'mcap-ros2-support',
    'mcap_ros2': 'mcap-ros2-support',
    'toppra': 'python3-toppra-pip',
    'rosbags': 'python3-rosbags-pip',
    'ray': None,
    'setuptools': None,
    'hypothesis': 'python3-hypothesis',
    'pytest': 'python3-pytest',
}
PIP_ONLY = {
    'ray': 'PyPI only (requirements.txt); only iprompt-evaluate --engine ray imports it, and its '
           'tests skip without it',
    'setuptools': 'setup.py only, part of every Python install',
}
#: ROS packages whose Python module has another name.
ROS_MODULES = {'tf2_ros': 'tf2_ros_py'}
#: Keys known to rosdistro's python.yaml (system packages) that package.xml may name.
SYSTEM_KEYS = set(v for v in PYTHON_KEYS.values() if v) | {'python3-pytest'}
#: Test-only packages of this repository, not dependencies.
LOCAL_TEST_MODULES = {'helpers'}
#: The hardening scenarios run from the tests and the benches only: what they import may be a
#: test_depend.
TEST_SUPPORT = ROOT / 'iprompt_ros' / 'testing'


def imported_modules(paths) -> dict[str, set[str]]:
    """Top-level module -> files of this package importing it (helpers/imports.py)."""
    return _imported_modules(paths, ROOT)


def declared_dependencies() -> dict[str, set[str]]:
    import xml.etree.ElementTree as ET

    tags = {}
    for element in ET.parse(ROOT / 'package.xml').getroot():
        if element.tag.endswith('depend'):
            tags.setdefault(element.tag, set()).add(element.text.strip())
    return tags


def test_every_import_has_a_declared_dependency():
    """What `rosdep install` must bring for the package to import on a real Jazzy machine."""
    declared = declared_dependencies()
    run_keys = declared.get('exec_depend', set()) | declared.get('depend', set())
    test_keys = declared.get('test_depend', set())
    sources = sorted((ROOT / 'iprompt_ros').rglob('*.py')) + sorted((ROOT / 'launch').glob('*.py'))
    missing = {}
    for module, files in imported_modules(sources).items():
        if module in sys.stdlib_module_names or module in ('iprompt_ros', '__future__'):
            continue
        if module in PYTHON_KEYS:
            key = PYTHON_KEYS[module]
            if key is None:
                assert module in PIP_ONLY, module
                continue
        else:
            key = ROS_MODULES.get(module, module)       # a ROS package: its module is its name
        support = all(TEST_SUPPORT in (ROOT / f).parents for f in files)
        if key not in run_keys and not (support and key in test_keys):
            missing[module] = (key, sorted(files))
    assert not missing, f'imported but not in package.xml (module: key, files): {missing}'
    requirements = (ROOT / 'requirements.txt').read_text()
    assert all(f'{module}==' in requirements for module in PIP_ONLY if module != 'setuptools')


def test_every_test_import_has_a_declared_dependency():
    """`colcon test` on a stock Jazzy install, after `rosdep install`, imports every test.

    toppra, rosbags and mcap_ros2 were imported by tests but declared nowhere.
    """
    declared = declared_dependencies()
    keys = set().union(*declared.values())
    missing = {}
    for module, files in imported_modules(sorted((ROOT / 'test').rglob('*.py'))).items():
        if module in sys.stdlib_module_names or module in LOCAL_TEST_MODULES | {'iprompt_ros'}:
            continue
        key = PYTHON_KEYS.get(module, ROS_MODULES.get(module, module))
        if key is None:
            assert module in PIP_ONLY, module
        elif key not in keys:
            missing[module] = (key, sorted(files))
    assert not missing, f'imported by tests but not in package.xml (module: key, files): {missing}'


def test_declared_system_keys_are_rosdistro_keys():
    """A key rosdep cannot resolve fails `rosdep install` for everyone.

    Only keys seen in rosdistro may be declared.
    """
    declared = set().union(*declared_dependencies().values())
    system = {key for key in declared if key.startswith('python3-')}
    assert system <= SYSTEM_KEYS, system - SYSTEM_KEYS
    assert 'python3-pybullet' not in declared and 'python3-mcap' not in declared   # no such keys
    # keys that are not python3-*: seen in rosdistro's python.yaml too
    assert {k for k in declared if '-' in k and not k.startswith('python3-')} <= {
        'mcap-ros2-support'}


def test_every_executable_named_in_launch_files_and_docs_exists():
    """launch/harvester.launch.py named `harvester_demo`, which no entry point provides."""
    import ast
    import re

    scripts = console_scripts()
    named: dict[str, str] = {}
    for path in sorted((ROOT / 'launch').glob('*.py')):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.keyword) and node.arg == 'executable':
                assert isinstance(
                    node.value, ast.Constant
                ), f'{path.name}: executable is not a literal'
                named[node.value.value] = path.name
    assert named, 'no Node(executable=...) found in launch/'
    texts = [
        ROOT / 'README.md',
        *sorted((ROOT / 'docs').glob('*.md')),
        *sorted((ROOT / 'launch').glob('*.py')),
    ]
    for path in texts:
        for name in re.findall(r'ros2 run iprompt_ros ([\w-]+)', path.read_text()):
            named[name] = path.name
        for name in re.findall(r'lib/iprompt_ros/([\w-]+)', path.read_text()):
            named[name] = path.name
    unknown = {name: where for name, where in named.items() if name not in scripts}
    assert not unknown, f'executables that setup.py does not install: {unknown}'
    assert set(EXECUTABLES) == scripts


def test_package_xml_declares_its_dependencies():
    text = (ROOT / 'package.xml').read_text()
    assert '<package format="3">' in text and '<build_type>ament_python</build_type>' in text
    for key in (
        'rclpy',
        'python3-numpy',
        'python3-scipy',
        'python3-yaml',
        'geometry_msgs',
        'trajectory_msgs',
        'control_msgs',
        'iprompt_msgs',
        'tf2_msgs',
        'vision_msgs',
        'python3-pytest',
        'python3-hypothesis',
    ):
        assert f'>{key}<' in text, key


@pytest.mark.skipif(not INSTALL.is_dir(), reason='no colcon install (run make setup)')
class TestInstalledLayout:
    def test_ament_index_marker_and_share(self):
        assert (
            INSTALL / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'iprompt_ros'
        ).is_file()
        assert (INSTALL / 'share' / 'iprompt_ros' / 'package.xml').is_file()
        assert (INSTALL / 'share' / 'iprompt_ros' / 'config' / 'planner.yaml').is_file()
        scenes = list((INSTALL / 'share' / 'iprompt_ros' / 'config' / 'scenes').glob('*.yaml'))
        assert len(scenes) == 12

    @pytest.mark.parametrize('name', EXECUTABLES)
    def test_executables_where_ros2_run_looks(self, name):
        exe = INSTALL / 'lib' / 'iprompt_ros' / name
        assert exe.is_file() and os.access(exe, os.X_OK)

    def test_found_the_ros2run_way_and_runs(self):
        # ros2run: get_package_prefix(pkg) from the ament index, then an executable of that
        # basename anywhere under <prefix>/lib/<pkg>.
        env = {**os.environ, 'AMENT_PREFIX_PATH': str(INSTALL)}
        script = (
            'from ament_index_python.packages import get_package_prefix; import os, sys; '
            'p = os.path.join(get_package_prefix("iprompt_ros"), "lib", "iprompt_ros"); '
            'print([os.path.join(r, f) for r, _, fs in os.walk(p) for f in fs if f == '
            'sys.argv[1]][0])'
        )
        found = subprocess.run(
            [sys.executable, '-c', script, 'iprompt-plan'],
            env=env,
            capture_output=True,
            text=True,
            check=True,
            timeout=60,
        ).stdout.strip()
        scene = INSTALL / 'share' / 'iprompt_ros' / 'config' / 'scenes' / 'c_iv.yaml'
        # run it from the install alone: not from this source tree
        env['PYTHONPATH'] = str(next((INSTALL / 'lib').glob('python3*/site-packages')))
        run = subprocess.run([found, str(scene), '--target', 'target', '--json'], env=env, cwd='/',
                             capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stderr
        data = json.loads(run.stdout)
        # C_IV's occluder n1 is in the funnel's way: pushed, or passed through a gap beside it
        assert data['target'] == 'target'
        assert [p['fruit_id'] for p in data['pushes']] == ['n1'] or 'pass_low:n1' in data[
            'via_kinds'
        ]


@pytest.mark.skipif(not INSTALL.is_dir(), reason='no colcon install (run make setup)')
def test_installed_planner_node_starts_and_answers(spawn, ros_context, ros_env):
    """The install's planner_node, found as ros2run finds it, joins the graph and serves."""
    import rclpy
    from std_srvs.srv import Trigger

    exe = INSTALL / 'lib' / 'iprompt_ros' / 'planner_node'
    assert exe.is_file() and os.access(exe, os.X_OK)
    site = next((INSTALL / 'lib').glob('python3*/site-packages'))
    spawn([str(exe)], extra_env={'PYTHONPATH': str(site), 'AMENT_PREFIX_PATH': str(INSTALL)})
    node = rclpy.create_node('installed_probe', context=ros_context)
    try:
        client = node.create_client(Trigger, 'planner_node/pick_next')
        assert client.wait_for_service(
            timeout_sec=30.0
        ), 'installed planner_node never offered its service'
        future = client.call_async(Trigger.Request())
        executor = rclpy.executors.SingleThreadedExecutor(context=ros_context)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        answer = future.result()
        assert answer is not None and not answer.success and answer.message == 'no detections yet'
        executor.shutdown()
    finally:
        node.destroy_node()


#: Paths the docs name that are made, not shipped: by the build, a run, or a user's own workspace.
MADE = ('install/', 'build/', 'log/', 'runs/', 'plots/', 'eval/', '~/', '/', '$', 'src/', '.venv/')
#: Files the docs name that a command writes or the reader supplies, not the repository.
WRITTEN = {
    'SCENE.yaml': 'a placeholder for the reader\'s scene',
    'results.md': 'iprompt-evaluate writes it',
    'run.json': 'iprompt-evaluate --in-process writes it, beside its journal',
    'permissions.xml': 'SROS2 writes it into the keystore',
    'policy.xml': 'ros2 security generate_policy',
}


def mentioned_paths(text: str) -> set[str]:
    """Every file path a text names.

    A path is ``dir/file.ext`` or a bare ``file.ext`` with a file's extension.
    """
    import re

    # a stem may hold dots itself: harvester.launch.py is one file, not harvester.launch
    pattern = (r'(?<![\w./<-])((?:[\w.-]+/)*[\w-]+(?:\.[\w-]+)*'
               r'\.(?:md|py|yaml|yml|urdf|xml|txt|sh|tex|json|cfg|rviz|launch))\b')
    return {m for m in re.findall(pattern, text) if not m.startswith(MADE) and m not in WRITTEN}


def test_every_repository_path_in_the_docs_exists():
    """The docs pointed to READING.md (24 times), which is not in this repository."""
    texts = [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]
    tracked = subprocess.run(
        ['git', 'ls-files'], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    names = {Path(t).name for t in tracked}
    missing = []
    for path in texts:
        for mention in sorted(mentioned_paths(path.read_text())):
            if mention.startswith('../') or '/../' in mention:
                found = False                                  # outside this repository
            elif '/' in mention:
                found = (ROOT / mention).exists() or (path.parent / mention).exists()
            else:
                found = mention in names or (path.parent / mention).exists()
            if not found:
                missing.append(f'{path.relative_to(ROOT)}: {mention}')
    assert not missing, missing
    # it would find them
    assert mentioned_paths('see READING.md, docs/x.md and ../shared/y.md') == {
        'READING.md', 'docs/x.md', '../shared/y.md'}
    # ... and comments, docstrings and configuration say where the reading is, too.
    stale = [t for t in tracked if Path(t).suffix in ('.py', '.yaml', '.md', '.xml')
             and 'READING.md' in (ROOT / t).read_text() and t != 'test/test_package.py']
    assert not stale, stale


def top_level_imports(source: str) -> set[str]:
    """Return the top-level modules a Python source imports absolutely (also inside functions)."""
    import ast

    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names |= {alias.name.split('.')[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split('.')[0])
    return names


def test_no_test_imports_another_test_or_a_bench():
    """test_report imported test_replay, which imported test_recording and test_planner_node.

    A test file is collected and run by pytest, so what tests share lives in test/helpers/ (or in
    conftest.py's fixtures); the benches are command lines, not libraries.
    """
    import re

    benches = {path.stem for path in (ROOT / 'bench').glob('*.py')} | {'bench'}
    found = []
    for path in sorted((ROOT / 'test').rglob('*.py')):
        text, where = path.read_text(), path.relative_to(ROOT)
        found += [f'{where} imports {m}' for m in sorted(top_level_imports(text))
                  if m.startswith('test_') or m in benches]
        found += [f'{where}: {line.strip()}' for line in text.splitlines()
                  if re.search(r'sys\.path\.(insert|append)\(.*bench', line)]
    assert not found, found
    # ... and it would see them, also inside a function
    assert top_level_imports('def f():\n    from test_replay import Run\nimport hardening\n') == {
        'test_replay', 'hardening'}


def layout_table() -> dict[str, list[Path]]:
    """Return the README's layout table: each row's first cell -> the paths it names.

    A name after the first one of a cell is taken beside the first
    (``iprompt_ros/planning/scene.py``, ``clusters.py``), else from the repository's root
    (``config/*.yaml``).
    """
    import re

    text = (ROOT / 'README.md').read_text()
    table = text[text.index('## Layout'):]
    table = table[:table.index('\n\n', table.index('| path |'))]
    rows = {}
    for line in table.splitlines():
        cell = line.split('|')[1].strip() if line.startswith('| `') else ''
        names = re.findall(r'`([^`]+)`', cell)
        if not names:
            continue
        first = ROOT / names[0]
        paths = [first]
        for name in names[1:]:
            beside = first.parent / name
            found = beside.exists() or list(beside.parent.glob(beside.name))
            paths.append(beside if found else ROOT / name)
        rows[cell] = paths
    return rows


def test_the_readme_layout_table_matches_the_tree():
    """Every path in the README's layout table exists.

    Every module and subpackage at the top of the package also has a row: the table had no row for
    replay.py, errors.py, frames.py, ...
    """
    rows = layout_table()
    named = [path for paths in rows.values() for path in paths]
    missing = [str(p.relative_to(ROOT)) for p in named
               if not (p.exists() or list(p.parent.glob(p.name)))]
    assert not missing, f'the layout table names what is not there: {missing}'
    package = ROOT / 'iprompt_ros'
    tree = [p for p in sorted(package.iterdir()) if (p.suffix == '.py' and p.name != '__init__.py')
            or (p.is_dir() and (p / '__init__.py').is_file())]
    unnamed = [str(p.relative_to(ROOT)) for p in tree if p not in named]
    assert not unnamed, f'modules and packages without a row in the README layout table: {unnamed}'
    assert (ROOT / 'docs' / 'architecture.md').is_file()
