"""ament_python build of iprompt_ros: colcon (or pip) installs the package, its data and executables."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'iprompt_ros'


def share(folder: str, pattern: str = '*') -> tuple[str, list[str]]:
    return (f'share/{PACKAGE}/{folder}', sorted(p for p in glob(f'{folder}/{pattern}') if os.path.isfile(p)))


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
    entry_points={
        'console_scripts': [
            'iprompt-plan = iprompt_ros.tools.plan:main',
            'iprompt-demo = iprompt_ros.tools.demo:main',
            'planner_node = iprompt_ros.nodes.planner_node:main',
            'harvester_sim_node = iprompt_ros.nodes.harvester_sim_node:main',
            'run_recorder_node = iprompt_ros.nodes.run_recorder_node:main',
            'iprompt-bag = iprompt_ros.tools.bag:main',
            'iprompt-replay = iprompt_ros.tools.replay:main',
            'iprompt-report = iprompt_ros.tools.report:main',
            'iprompt-evaluate = iprompt_ros.tools.evaluate:main',
        ],
    },
)
