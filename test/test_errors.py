"""printable(): names read from files reach a terminal or a log with no control or bidi char."""

import string
import unicodedata

import pytest

from iprompt_ros.errors import BIDI_CONTROLS, UNPRINTABLE, first_unprintable, printable

from helpers.optional import require

require('hypothesis')
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@given(st.text())
def test_the_output_holds_no_control_and_no_bidi_character(text):
    shown = printable(text)
    assert not UNPRINTABLE.intersection(shown)
    assert len(shown.splitlines()) <= 1, shown          # one line, whatever the text
    assert first_unprintable(shown) is None


@given(st.text(alphabet=string.printable[:95]))            # space to tilde
def test_printable_ascii_is_unchanged(text):
    assert printable(text) == text and first_unprintable(text) is None


@given(st.text(alphabet=st.characters(blacklist_categories=('Cc', 'Cf', 'Zl', 'Zp', 'Cs'))))
def test_letters_accents_and_cjk_are_unchanged(text):
    assert printable(text) == text


@pytest.mark.parametrize('text, shown', [
    ('t\n[ERROR] fake log line', 't\\n[ERROR] fake log line'),
    ('a\x00b\rc\td', 'a\\x00b\\rc\\td'),
    ('\x1b[31mred', '\\x1b[31mred'),
    ('\x7f\x85', '\\x7f\\x85'),
    ('abc\u202edcba', 'abc\\u202edcba'),
    ('\u2066x\u2069\u200e\u200f\u061c', '\\u2066x\\u2069\\u200e\\u200f\\u061c'),
    ('line\u2028break', 'line\\u2028break'),
    ('fraise \u00e9t\u00e9 \u8349\u8393', 'fraise \u00e9t\u00e9 \u8349\u8393'),
])
def test_each_escape_reads_as_in_a_python_literal(text, shown):
    assert printable(text) == shown
    assert first_unprintable(text) == next((c for c in text if c in UNPRINTABLE), None)


def test_every_c0_c1_and_bidi_control_is_escaped():
    controls = {chr(c) for c in range(0x110000) if unicodedata.category(chr(c)) == 'Cc'}
    assert controls <= UNPRINTABLE          # C0, DEL and C1: Unicode's Cc
    assert BIDI_CONTROLS == set('\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069'
                                '\u200e\u200f\u061c')
    assert BIDI_CONTROLS <= UNPRINTABLE
    assert printable(42) == '42'            # any object, as str() gives it
