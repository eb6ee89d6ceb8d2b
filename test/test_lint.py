"""The ament linters' checks, through ruff: pycodestyle, pyflakes and pep257 docstrings.

ruff.toml holds the configuration (99 columns, ament_pep257's ignores); the scope is what
ament_flake8 and ament_pep257 check in this package.
"""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCOPE = ['iprompt_ros', 'test', 'bench', 'launch', 'setup.py',
         *sorted(str(p.relative_to(ROOT)) for p in (ROOT / 'scripts').glob('*.py'))]


def ruff(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """Run ruff (pinned in requirements.txt) with this package's ruff.toml."""
    command = [sys.executable, '-m', 'ruff', *args, '--config', str(ROOT / 'ruff.toml'),
               '--no-cache']
    done = subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=60)
    assert 'No module named ruff' not in done.stderr, (
        'ruff is not installed: pip install -r requirements.txt (or `make setup`)')
    return done


def test_the_package_is_clean_under_the_linters():
    """Every line within 99 columns, no pyflakes finding, pep257 docstrings."""
    done = ruff('check', '--output-format', 'concise', *SCOPE)
    assert done.returncode == 0, f'ruff check found:\n{done.stdout}{done.stderr}'


def test_the_configuration_catches_what_ament_would(tmp_path):
    """A line of 100 columns, an unused import and a two-line summary are each reported."""
    sample = tmp_path / 'sample.py'
    sample.write_text(
        'import os\n\n\n'
        'def f():\n'
        '    """A summary that goes on\n    onto a second line."""\n'
        f"    return '{'x' * 87}'\n")
    done = ruff('check', '--output-format', 'concise', str(sample), cwd=tmp_path)
    assert done.returncode == 1, done.stdout + done.stderr
    for code in ('E501', 'F401', 'D205'):
        assert code in done.stdout, (code, done.stdout)
