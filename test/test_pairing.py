"""FramePairer: a frame's ripe and unripe arrays paired by stamp, whatever their order."""

from __future__ import annotations

import random

import pytest

from iprompt_ros.perception.pairing import FramePairer

from helpers.optional import require

require('hypothesis')
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def feed(pairer: FramePairer, arrays: list[tuple[str, float, str]]) -> list[tuple[str, str]]:
    pairs = []
    for kind, stamp, item in arrays:
        pair = pairer.add(kind, stamp, item)
        if pair is not None:
            pairs.append(pair)
    return pairs


def test_one_detector_pairs_each_frame():
    arrays = [(kind, t, f'{kind}{t}') for t in (1.0, 2.0, 3.0) for kind in ('ripe', 'unripe')]
    assert feed(FramePairer(), arrays) == [('ripe1.0', 'unripe1.0'), ('ripe2.0', 'unripe2.0'),
                                           ('ripe3.0', 'unripe3.0')]


def test_two_interleaved_detectors_pair_each_its_own_frame():
    # R10: ripe A, ripe B, unripe A, unripe B. Keeping the latest of each paired B only.
    arrays = [('ripe', 1.0, 'rA'), ('ripe', 1.05, 'rB'), ('unripe', 1.0, 'uA'),
              ('unripe', 1.05, 'uB')]
    assert feed(FramePairer(), arrays) == [('rA', 'uA'), ('rB', 'uB')]


def test_unripe_first_pairs_too():
    assert feed(FramePairer(), [('unripe', 4.0, 'u'), ('ripe', 4.0, 'r')]) == [('r', 'u')]


def test_tolerance_pairs_near_stamps_and_the_nearest():
    pairer = FramePairer(tolerance=0.05)
    arrays = [('ripe', 1.00, 'r1'), ('ripe', 1.04, 'r2'), ('unripe', 1.03, 'u')]
    assert feed(pairer, arrays) == [('r2', 'u')]
    assert feed(FramePairer(tolerance=0.01), [('ripe', 1.0, 'r'), ('unripe', 1.03, 'u')]) == []


def test_arrays_older_than_a_pair_are_dropped():
    pairer = FramePairer()
    feed(pairer, [('ripe', 1.0, 'r1'), ('ripe', 2.0, 'r2'), ('unripe', 2.0, 'u2')])
    # r1's partner comes late: its frame is older than the one taken
    assert pairer.add('unripe', 1.0, 'u1') is None


def test_keep_bounds_what_waits_for_a_partner():
    pairer = FramePairer(keep=3)
    feed(pairer, [('ripe', float(t), f'r{t}') for t in range(10)])
    assert pairer.add('unripe', 6.0, 'u6') is None          # dropped: older than the 3 kept
    assert pairer.add('unripe', 8.0, 'u8') == ('r8', 'u8')


def test_stamps_that_go_back_still_pair():
    # a simulation reset: its clock starts again
    arrays = [('ripe', 9.0, 'r9'), ('unripe', 9.0, 'u9'), ('ripe', 0.1, 'r0'),
              ('unripe', 0.1, 'u0')]
    assert feed(FramePairer(), arrays) == [('r9', 'u9'), ('r0', 'u0')]


@pytest.mark.parametrize('kwargs', [{'tolerance': -1.0}, {'tolerance': float('nan')},
                                    {'keep': 0}])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        FramePairer(**kwargs)


def test_an_unknown_kind_is_refused():
    with pytest.raises(ValueError, match='kind'):
        FramePairer().add('green', 1.0, 'x')


@given(st.integers(min_value=1, max_value=4), st.integers(min_value=0, max_value=2**32))
def test_detectors_interleaved_in_any_order_pair_every_round(detectors, seed):
    """Up to 4 detectors; in each round their arrays come in any order."""
    rng = random.Random(seed)
    arrays = []
    for t in range(5):
        round_ = [(kind, t + 0.01 * d, f'{kind[0]}{t + 0.01 * d}')
                  for d in range(detectors) for kind in ('ripe', 'unripe')]
        rng.shuffle(round_)
        arrays.extend(round_)
    pairs = feed(FramePairer(keep=2 * detectors), arrays)
    assert all(r[1:] == u[1:] for r, u in pairs)           # one stamp per pair
    stamps = [float(r[1:]) for r, _ in pairs]
    assert len(stamps) == len(set(stamps))                  # each frame once
    # the first frame of a round to complete is always taken: no round goes unpaired
    assert {int(s) for s in stamps} == set(range(5))
    if detectors == 1:
        assert len(pairs) == 5
