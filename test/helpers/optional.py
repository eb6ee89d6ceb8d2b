"""Test-only libraries: a test that needs one skips, with the reason, where it is absent.

On a real Jazzy install `rosdep install` brings package.xml's test_depend keys, but the tests may
be run without them, and a skip then names what is missing and where it comes from. CI runs every
test: there ``IPROMPT_REQUIRE_TEST_DEPS=1`` (the Makefile's test target) turns a missing library
into an error, so that no test is skipped quietly.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

import pytest

#: Set (to anything but 0) where every test must run: a missing library fails instead of skipping.
SWITCH = 'IPROMPT_REQUIRE_TEST_DEPS'

#: Why each library is needed and how it is installed, for the skip's reason.
REASONS = {
    'hypothesis': 'the property tests draw their examples with hypothesis (rosdep key '
                  'python3-hypothesis, a test_depend)',
    'toppra': 'the time scaling is compared against toppra (rosdep key python3-toppra-pip, a '
              'test_depend)',
    'rosbags': 'bags are read back with rosbags, an independent reader (rosdep key '
               'python3-rosbags-pip, a test_depend)',
    'mcap_ros2': "bags are decoded with mcap_ros2's reader (rosdep key mcap-ros2-support)",
    'diagnostic_msgs': 'the damaged bags carry diagnostic_msgs (a test_depend)',
    'ray': 'Ray is optional on a real install: pip install ray==2.60.0 (requirements.txt)',
    'catkin_pkg': "rosdep's package discovery is catkin_pkg's (python3-catkin-pkg, which rosdep "
                  'itself depends on)',
    'colcon_core': "colcon's package discovery needs colcon (python3-colcon-common-extensions)",
}


def required() -> bool:
    """Whether every test-only library must be present (CI), so that none is skipped."""
    return os.environ.get(SWITCH, '') not in ('', '0')


def require(name: str, reason: str | None = None) -> ModuleType:
    """Import module ``name``, or skip the calling test (module) with the reason when absent.

    Under ``IPROMPT_REQUIRE_TEST_DEPS=1`` its absence is an ImportError instead: a failure.
    """
    why = reason or REASONS.get(name.split('.')[0], f'{name} is a test-only library')
    if not required():
        return pytest.importorskip(name, reason=f'{name} is not installed: {why}')
    try:
        return importlib.import_module(name)
    except ImportError as error:
        raise ImportError(f'{name} is not installed, and {SWITCH}={os.environ[SWITCH]} requires '
                          f'every test-only library: {why}') from error
