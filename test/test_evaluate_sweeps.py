"""iprompt-evaluate --sweep: a grid of planner parameters.

It gives a column per parameter, a table row per configuration and kind, and a guard against
tuning on the held-out split.
"""

import math

import pytest

from iprompt_ros.cli import evaluate
from iprompt_ros.evaluation.results import (PickRow, best_configuration, read_csv, sweep_table,
                                            write_csv)

GRID = ['--sweep', 'sip.low_occlusion_margin=0.0,0.006', '--sweep', 'sip.push_overlap=0.005,0.01']


def test_a_two_by_two_sweep_gives_a_column_per_parameter_and_a_row_per_configuration(
        tmp_path, capsys):
    code = evaluate.main(['--in-process', '--clusters', 'tuning:6', '--scenes', '', '--modes',
                          'iprompt,no_push', '--jobs', '2', '--no-progress', '--output',
                          str(tmp_path), *GRID])
    assert code == 0
    rows = read_csv(tmp_path / 'results.csv')
    assert len(rows) == 4 * 6 * 2                 # configurations x clusters x modes
    header = (tmp_path / 'results.csv').read_text().splitlines()[0].split(',')
    assert header[-2:] == ['sip.low_occlusion_margin', 'sip.push_overlap']
    grid = {(r.swept['sip.low_occlusion_margin'], r.swept['sip.push_overlap']) for r in rows}
    assert grid == {(0.0, 0.005), (0.0, 0.01), (0.006, 0.005), (0.006, 0.01)}
    for configuration in grid:
        mine = [r for r in rows if (r.swept['sip.low_occlusion_margin'],
                                    r.swept['sip.push_overlap']) == configuration]
        assert sorted({r.kind for r in mine}) == ['above', 'below', 'control', 'front', 'mixed',
                                                  'side']
    out = capsys.readouterr().out
    table = [line for line in out.splitlines() if line.startswith('| 0')]
    assert len(table) == 4 * 7, out               # 6 kinds and all occluded, per configuration
    assert 'most clean I-ProMP picks of occluded clusters: sip.low_occlusion_margin=' in out
    markdown = (tmp_path / 'results.md').read_text()
    assert '| sip.low_occlusion_margin | sip.push_overlap | kind | picks | iprompt clean | ' \
           'no_push clean | rescued | spoiled |' in markdown
    assert '\n### sip.low_occlusion_margin=0.006 sip.push_overlap=0.01\n' in markdown


def test_a_sweep_refuses_the_held_out_split_unless_asked(capsys):
    with pytest.raises(SystemExit) as exit_:
        evaluate.parse_arguments(['--in-process', '--clusters', 'held_out:6', *GRID])
    assert exit_.value.code == 2
    assert 'voids it as a test' in capsys.readouterr().err
    args = evaluate.parse_arguments(['--in-process', '--clusters', 'held_out:6', '--split',
                                     'held_out', *GRID])
    assert len(args.plans) == 4
    # evaluating one configuration there (--set) is what the held-out split is for
    args = evaluate.parse_arguments(['--in-process', '--clusters', 'held_out:6', '--set',
                                     'sip.push_overlap=0.01'])
    assert len(args.plans) == 1 and args.plans[0].setting.params.sip.push_overlap == 0.01


@pytest.mark.parametrize('sweep, message', [
    ('sip.push_overlap', 'NAME=V1,V2'),
    ('sip.push_overlap=', 'at least one VALUE'),
    ('sip.no_such=1,2', 'no_such'),
    ('sip.push_overlap=-1,0.01', 'push_overlap'),
])
def test_bad_sweeps_exit_2_with_the_reason(sweep, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        evaluate.parse_arguments(['--in-process', '--sweep', sweep])
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


def test_a_parameter_swept_and_set_at_once_is_refused(capsys):
    with pytest.raises(SystemExit):
        evaluate.parse_arguments(['--in-process', '--sweep', 'sip.push_overlap=0.01,0.02',
                                  '--set', 'sip.push_overlap=0.01'])
    assert 'given twice' in capsys.readouterr().err


def _row(kind, mode, clean, margin, k=0):
    return PickRow(scene=f'{kind}_{k}', target='target', mode=mode, kind=kind, clean=clean,
                   swept={'sip.margin': margin})


def test_the_best_configuration_has_the_most_clean_occluded_picks_then_the_fewest_spoiled(
        tmp_path):
    rows = []
    for margin, cleans in ((0.0, (True, False)), (0.004, (True, True)), (0.008, (True, True))):
        for k, clean in enumerate(cleans):
            rows += [_row('below', 'iprompt', clean, margin, k),
                     _row('below', 'no_push', k == 0, margin, k),
                     _row('control', 'iprompt', True, margin, k)]
    # 0.008 as clean as 0.004, but it spoils a front pick that no pushing picks cleanly
    rows += [_row('front', 'iprompt', False, 0.008), _row('front', 'no_push', True, 0.008),
             _row('front', 'iprompt', True, 0.008, 1), _row('front', 'no_push', True, 0.008, 1)]
    rows += [_row('front', 'iprompt', True, m) for m in (0.0, 0.004)]
    rows += [_row('front', 'no_push', True, m) for m in (0.0, 0.004)]
    best, clean, spoiled = best_configuration(rows)
    assert best == (('sip.margin', 0.004),) and (clean, spoiled) == (3, 0)
    # a tie keeps the current values: 0.0 is as good as 0.004 once its one failure is clean
    tied = [r if not (r.swept['sip.margin'] == 0.0 and r.scene == 'below_1') else
            _row('below', 'iprompt', True, 0.0, 1) for r in rows]
    assert best_configuration(tied)[0] == (('sip.margin', 0.0),)            # the first of the tie
    kept = best_configuration(tied, current=(('sip.margin', 0.004),))[0]
    assert kept == (('sip.margin', 0.004),)
    assert best_configuration(tied, current=(('sip.margin', 0),))[0] == (('sip.margin', 0.0),)
    table = sweep_table(rows, ['iprompt', 'no_push'])
    assert '| 0.004 | all occluded | 3 | 100.0 % (3/3) |' in table
    # the swept values survive results.csv
    write_csv(rows, tmp_path / 'results.csv')
    assert [r.swept for r in read_csv(tmp_path / 'results.csv')] == [r.swept for r in rows]
    assert all(math.isnan(r.plan_time_s) for r in read_csv(tmp_path / 'results.csv'))
