"""ament_python build of iprompt_ros.

Colcon (or pip) installs the package, its data and executables.
"""

import os
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.install_scripts import install_scripts

PACKAGE = 'iprompt_ros'

#: Put in each installed executable after its first line: without `source install/setup.bash`
#: nothing puts this install's site-packages on sys.path, and the entry point died with
#: PackageNotFoundError.
FIND_INSTALL = """# iprompt_ros: this install's packages, without `source install/setup.bash`
import os as _os, sys as _sys
_here = _os.path.dirname(_os.path.realpath(__file__))
_site = _os.path.normpath(_os.path.join(_here, {relative!r}))
if _os.path.isdir(_site) and _site not in _sys.path:
    _sys.path.insert(0, _site)
    _os.environ['PYTHONPATH'] = _os.pathsep.join(
        filter(None, [_site, _os.environ.get('PYTHONPATH')]))
"""


class InstallScripts(install_scripts):
    """Console scripts that find the package next to them (under lib/python3.X/site-packages)."""

    def write_script(self, script_name, contents, mode='t', *ignored):
        if mode == 't' and contents.startswith('#!'):
            library = self.get_finalized_command('install').install_lib
            relative = os.path.relpath(library, self.install_dir)
            shebang, _, rest = contents.partition('\n')
            contents = f'{shebang}\n{FIND_INSTALL.format(relative=relative)}{rest}'
        return super().write_script(script_name, contents, mode, *ignored)


def share(folder: str, pattern: str = '*') -> tuple[str, list[str]]:
    return (
        f'share/{PACKAGE}/{folder}',
        sorted(p for p in glob(f'{folder}/{pattern}') if os.path.isfile(p)),
    )


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        share('config', '*.yaml'),
        share('config', '*.rviz'),
        share('config', '*.foxglove.json'),
        share('config/scenes', '*.yaml'),
        share('config/scenes/rows', '*.yaml'),
        share('config/ros2_control', '*'),
        share('launch', '*.py'),
        share('urdf', '*.urdf'),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'PyYAML'],
    zip_safe=True,
    maintainer='iprompt_ros maintainers',
    maintainer_email='iprompt-ros@example.org',
    description='Interactive ProMP planning to push occluding fruits, with ROS 2 nodes around it',
    license='Apache-2.0',
    tests_require=['pytest', 'hypothesis'],
    cmdclass={'install_scripts': InstallScripts},
    entry_points={
        'console_scripts': [
            'iprompt-plan = iprompt_ros.cli.plan:main',
            'iprompt-demo = iprompt_ros.cli.demo:main',
            'planner_node = iprompt_ros.nodes.planner_node:main',
            'harvester_sim_node = iprompt_ros.nodes.harvester_sim_node:main',
            'run_recorder_node = iprompt_ros.nodes.run_recorder_node:main',
            'allocator_node = iprompt_ros.nodes.allocator_node:main',
            'iprompt-bag = iprompt_ros.cli.bag:main',
            'iprompt-replay = iprompt_ros.cli.replay:main',
            'iprompt-report = iprompt_ros.cli.report:main',
            'iprompt-evaluate = iprompt_ros.cli.evaluate:main',
        ],
    },
)
