"""The command lines' shared argument types: every number finite and in range, refused in one line.

Each command's own refusals (``iprompt-evaluate --timeout nan``, ``--seed -1``, ...) are in its
test module; here, the helpers, and every parser of ``iprompt_ros.cli`` against NaN and infinity.
"""

import argparse
import math

import pytest

from iprompt_ros.cli import bag, demo, plan, replay, report
from iprompt_ros.cli.arguments import ArgumentParser, bounded_int, finite_float

from helpers.optional import require

require('hypothesis')
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_finite_float_takes_what_is_in_range_and_refuses_the_rest(value):
    parse = finite_float(0.0, 10.0, low_open=True)
    text = repr(value)
    if math.isfinite(value) and 0.0 < value <= 10.0:
        assert parse(text) == value
    else:
        with pytest.raises(argparse.ArgumentTypeError, match='give a finite number > 0 and <= 10'):
            parse(text)


@pytest.mark.parametrize('text', ['nan', 'NaN', '-nan', 'inf', '-inf', 'Infinity', '1e999', '',
                                  'five', '0x10'])
def test_no_nan_infinity_or_word_passes_an_unbounded_float(text):
    with pytest.raises(argparse.ArgumentTypeError, match='give a finite number'):
        finite_float()(text)


@given(st.integers(min_value=-10**6, max_value=10**6))
def test_bounded_int_takes_what_is_in_range_and_refuses_the_rest(value):
    parse = bounded_int(0, 1000)
    if 0 <= value <= 1000:
        assert parse(str(value)) == value
    else:
        with pytest.raises(argparse.ArgumentTypeError, match='give an integer from 0 to 1000'):
            parse(str(value))


@pytest.mark.parametrize('text', ['1.5', '1e3', 'nan', '', 'one', '9' * 5000])
def test_bounded_int_refuses_what_is_not_an_integer_and_names_it_briefly(text):
    with pytest.raises(argparse.ArgumentTypeError, match='give an integer >= 0') as refused:
        bounded_int(0)(text)
    assert len(str(refused.value)) < 100


def test_a_refusal_is_one_line_and_exit_2_with_the_argument_escaped(capsys):
    parser = ArgumentParser(prog='tool')
    parser.add_argument('--n', type=bounded_int(1, 9))
    parser.add_argument('--mode', choices=('a', 'b'))
    for argv, words in ((['--n', '0'], "argument --n: '0': give an integer from 1 to 9"),
                        (['--mode', 'x\n[ERROR] fake'], "invalid choice: 'x\\n[ERROR] fake'"),
                        (['--what'], 'unrecognized arguments: --what')):
        with pytest.raises(SystemExit) as exit_info:
            parser.parse_args(argv)
        err = capsys.readouterr().err
        assert exit_info.value.code == 2
        assert err.startswith('tool: error: ') and words in err and err.count('\n') == 1, err


NOT_FINITE = ('nan', 'inf', '-inf')


@pytest.mark.parametrize('main, argv', [
    (demo.main, ['--timeout={}']),
    (demo.main, ['--real-time-factor={}']),
    (replay.main, ['bag', '--rate={}']),
    (replay.main, ['bag', '--clock={}']),
    (replay.main, ['bag', '--wait-for-subscribers={}']),
    (replay.main, ['bag', '--delay={}']),
    (replay.main, ['bag', '--replan', '--tolerance={}']),
    (replay.main, ['bag', '--replan', '--time-tolerance={}']),
])
def test_every_numeric_option_refuses_nan_and_infinity_in_one_line(main, argv, capsys):
    """Before: demo --timeout inf waited for ever; a NaN passed a check made by comparison.

    ``--option=-inf``: argparse takes a separate ``-inf`` for an option.
    """
    for value in NOT_FINITE:
        with pytest.raises(SystemExit) as exit_info:
            main([a.format(value) for a in argv])
        err = capsys.readouterr().err
        assert exit_info.value.code == 2 and err.count('\n') == 1, err
        assert 'give a finite number' in err, err


@pytest.mark.parametrize('main, argv', [(plan.main, []), (bag.main, ['info']), (report.main, []),
                                        (replay.main, [])])
def test_a_missing_argument_is_one_line_too(main, argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and err.count('\n') == 1 and 'required' in err, err
