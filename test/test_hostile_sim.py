"""Hostile input, round two, at CI size.

The scenarios are those of ``iprompt_ros.testing.hostile_sim``, ``hostile_scenes`` and
``damaged_bags``, at full size through ``bench/hardening.py --only hostile_sim``: goals at and past
the joint limits with every tolerance, hostile scene files as the simulation's ``scene`` parameter,
damaged bags and metadata through the bag tools. Each must find nothing.
"""

from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from helpers.optional import require  # noqa: E402

from iprompt_ros.cli import bag, replay, report  # noqa: E402
from iprompt_ros.testing import hostile_scenes, hostile_sim  # noqa: E402
from iprompt_ros.testing.damaged_bags import BagCommands, damaged_bags  # noqa: E402


def test_goals_at_and_past_the_limits_never_take_the_arm_past_them(harness):
    result = hostile_sim.limit_goals(harness, rounds=1, seed=2)
    print(result.summary())
    assert result.alive, result.summary()
    assert result.goals == len(hostile_sim.KINDS) * 6 == result.answered, result.summary()
    # Both sides exercised: refusals (what must be refused) and goals that ran.
    refused, succeeded = result.results.get('INVALID_GOAL', 0), result.results.get('SUCCESSFUL', 0)
    assert refused >= 20 and succeeded >= 3, result.summary()
    assert result.joint_states > 2000, result.summary()
    assert not result.escapes, '\n'.join(result.escapes[:10])


def test_hostile_scene_files_are_refused_in_time_and_a_good_one_takes_effect(harness):
    result = hostile_scenes.hostile_scenes(harness, mutations=3, seed=2)
    print(result.summary())
    assert result.alive and result.files >= 20 and result.refused >= 18, result.summary()
    assert not result.escapes, '\n'.join(result.escapes[:10])


def test_damaged_bags_and_metadata_never_lose_messages_unsaid(tmp_path):
    require('diagnostic_msgs')      # what damaged_bags writes
    commands = BagCommands(bag.main, report.main, replay.main)       # the tools under test
    result = damaged_bags(tmp_path, commands, cases=14, seed=2)
    print(result.summary())
    assert result.cases == 14 and result.damaged >= 5, result.summary()
    assert result.recovered >= 5, result.summary()
    assert not result.escapes, '\n'.join(result.escapes[:10])
