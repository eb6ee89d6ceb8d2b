"""The ament linters' checks: pycodestyle, pyflakes and pep257 docstrings.

On a Jazzy install ament_flake8 and ament_pep257 run them (test/flake8.ini, ament_pep257's pep257
convention); elsewhere ruff does (ruff.toml: 99 columns, ament_pep257's ignores), pinned in
requirements.txt. The scope is what ament_flake8 and ament_pep257 check in this package. With
neither, the tests skip with the reason, unless IPROMPT_REQUIRE_TEST_DEPS=1 (CI) requires them.
"""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.optional import SWITCH, required

ROOT = Path(__file__).resolve().parents[1]
SCOPE = ['iprompt_ros', 'test', 'bench', 'launch', 'setup.py',
         *sorted(str(p.relative_to(ROOT)) for p in (ROOT / 'scripts').glob('*.py'))]
#: ruff.toml's ignores of ament_pep257's pep257 convention: the missing docstrings.
PEP257_IGNORES = ['D100', 'D101', 'D102', 'D103', 'D104', 'D105', 'D106', 'D107']


def ament_linters():
    """Return ament_flake8's and ament_pep257's main modules, or None where they do not import."""
    try:
        from ament_flake8 import main as flake8
        from ament_pep257 import main as pep257
    except ImportError:
        return None
    return flake8, pep257


def linters() -> str:
    """Which linters run here: 'ament' (a Jazzy install) or 'ruff'; skip when neither is there."""
    if ament_linters() is not None:
        return 'ament'
    if importlib.util.find_spec('ruff') is not None:
        return 'ruff'
    why = ('neither ament_flake8 and ament_pep257 (the ament_lint packages, test_depends) nor '
           'ruff (pip install -r requirements.txt) is installed')
    if required():
        pytest.fail(f'{why}, and {SWITCH}=1 requires them')
    pytest.skip(why)


def ruff(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """Run ruff, pinned in requirements.txt, with this package's ruff.toml."""
    command = [sys.executable, '-m', 'ruff', *args, '--config', str(ROOT / 'ruff.toml'),
               '--no-cache']
    done = subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=60)
    assert 'No module named ruff' not in done.stderr, (
        'ruff is not installed: pip install -r requirements.txt (or `make setup`)')
    return done


def ament(paths: list[str], cwd: Path, monkeypatch: pytest.MonkeyPatch) -> tuple:
    """Run ament_flake8 and ament_pep257 over paths: flake8's rc and errors, pep257's rc."""
    flake8, pep257 = ament_linters()
    # ament_flake8 leaves out what lies under an AMENT_IGNORE below the working directory
    monkeypatch.chdir(cwd)
    rc, errors = flake8.main_with_errors(
        argv=['--config', str(ROOT / 'test' / 'flake8.ini'), *paths])
    pep257_rc = pep257.main(
        argv=['--convention', 'pep257', '--add-ignore', *PEP257_IGNORES, '--', *paths])
    return rc, errors, pep257_rc


def test_the_package_is_clean_under_the_linters(monkeypatch):
    """Every line within 99 columns, no pyflakes finding, pep257 docstrings."""
    if linters() == 'ament':
        rc, errors, pep257_rc = ament([str(ROOT / p) for p in SCOPE], ROOT, monkeypatch)
        assert rc == 0, 'ament_flake8 found:\n' + '\n'.join(errors)
        assert pep257_rc == 0, 'ament_pep257 found docstring errors (printed above)'
        return
    done = ruff('check', '--output-format', 'concise', *SCOPE)
    assert done.returncode == 0, f'ruff check found:\n{done.stdout}{done.stderr}'


def test_the_configuration_catches_what_ament_would(tmp_path, monkeypatch, capsys):
    """A line of 100 columns, an unused import and a two-line summary are each reported."""
    sample = tmp_path / 'sample.py'
    sample.write_text(
        'import os\n\n\n'
        'def f():\n'
        '    """A summary that goes on\n    onto a second line."""\n'
        f"    return '{'x' * 87}'\n")
    if linters() == 'ament':
        rc, errors, pep257_rc = ament([str(sample)], tmp_path, monkeypatch)
        assert rc == 1 and pep257_rc == 1, errors
        # ament_pep257 prints its findings to stderr
        captured = capsys.readouterr()
        found = '\n'.join(errors) + captured.out + captured.err
        for code in ('E501', 'F401', 'D205'):
            assert code in found, (code, found)
        return
    done = ruff('check', '--output-format', 'concise', str(sample), cwd=tmp_path)
    assert done.returncode == 1, done.stdout + done.stderr
    for code in ('E501', 'F401', 'D205'):
        assert code in done.stdout, (code, done.stdout)
