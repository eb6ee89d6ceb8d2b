"""The journal of finished picks: written line by line, read back whole, a torn line dropped."""

import math

import pytest

from iprompt_ros.evaluation.journal import (JOURNAL, Journal, JournalError, pick_key,
                                            read_journal, read_run_file, write_run_file)
from iprompt_ros.evaluation.results import PickRow


def _row(scene: str, **values) -> PickRow:
    return PickRow(scene=scene, target='target', mode='iprompt', **values)


def test_rows_come_back_as_they_went_in(tmp_path):
    rows = {pick_key('truth', (), f's{k}', 'target', 'iprompt'):
            _row(f's{k}', success=True, plan_time_s=0.1 + k / 3, replans=k, swept={'a.b': 0.004})
            for k in range(5)}
    rows[pick_key('camera', (('a.b', 0.004),), 's9', 'target', 'iprompt')] = _row('s9')
    with Journal(tmp_path) as journal:
        for key, row in rows.items():
            journal.write(key, row)
    back = read_journal(tmp_path)
    assert list(back) == list(rows)
    for key, row in rows.items():
        for name, value in vars(row).items():
            other = getattr(back[key], name)
            assert other == value or (math.isnan(value) and math.isnan(other)), name


def test_a_torn_last_line_is_dropped_and_cut_from_the_file(tmp_path):
    with Journal(tmp_path) as journal:
        journal.write(pick_key('truth', (), 's0', 'target', 'iprompt'), _row('s0'))
    whole = (tmp_path / JOURNAL).read_bytes()
    (tmp_path / JOURNAL).write_bytes(whole + whole[:40])
    assert list(read_journal(tmp_path)) == [pick_key('truth', (), 's0', 'target', 'iprompt')]
    assert (tmp_path / JOURNAL).read_bytes() == whole
    with Journal(tmp_path) as journal:              # appended picks start on a line of their own
        journal.write(pick_key('truth', (), 's1', 'target', 'iprompt'), _row('s1'))
    assert len(read_journal(tmp_path)) == 2


def test_a_pick_written_twice_counts_once(tmp_path):
    key = pick_key('truth', (), 's0', 'target', 'iprompt')
    with Journal(tmp_path) as journal:
        journal.write(key, _row('s0', success=True))
        journal.write(key, _row('s0', success=False))
    assert read_journal(tmp_path)[key].success is True


def test_keys_tell_perceptions_configurations_and_modes_apart():
    keys = {pick_key(p, s, 'scene', 'target', m) for p in ('truth', 'camera')
            for s in ((), (('sip.x', 0.0),), (('sip.x', 0.002),)) for m in ('iprompt', 'no_push')}
    assert len(keys) == 12


def test_what_is_not_a_journal_is_refused(tmp_path):
    good = '{"key": "k", "row": {"scene": "s", "target": "t", "mode": "m"}}'
    (tmp_path / JOURNAL).write_text(f'{good}\nnot json\n')
    with pytest.raises(JournalError, match=':2: not a pick'):
        read_journal(tmp_path)
    assert read_journal(tmp_path / 'nothing') == {}


def test_run_file_round_trip_and_errors(tmp_path):
    write_run_file(tmp_path, ['--in-process', '--scenes', ''])
    assert read_run_file(tmp_path) == ['--in-process', '--scenes', '']
    with pytest.raises(JournalError, match='does not exist'):
        read_run_file(tmp_path / 'other')
    (tmp_path / 'run.json').write_text('{"argv": [1]}')
    with pytest.raises(JournalError, match='not a list of strings'):
        read_run_file(tmp_path)
