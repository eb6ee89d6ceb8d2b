"""Test-only libraries: absent, a test skips with the reason; under the CI switch, it fails.

The switch is ``IPROMPT_REQUIRE_TEST_DEPS=1`` (:mod:`helpers.optional`), which ``make test`` and
.ci/run set, so that CI never passes with tests skipped for want of a library.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.imports import imported_modules
from helpers.optional import REASONS, SWITCH, require

ROOT = Path(__file__).resolve().parents[1]
ABSENT = 'iprompt_no_such_module'


def test_an_absent_library_skips_with_its_reason(monkeypatch):
    monkeypatch.delenv(SWITCH, raising=False)
    with pytest.raises(pytest.skip.Exception, match='not installed: needed for the check'):
        require(ABSENT, reason='needed for the check')
    monkeypatch.setenv(SWITCH, '0')
    with pytest.raises(pytest.skip.Exception):
        require(ABSENT)


def test_under_the_switch_an_absent_library_is_an_error(monkeypatch):
    monkeypatch.setenv(SWITCH, '1')
    with pytest.raises(ImportError, match=f'{SWITCH}=1 requires every test-only library'):
        require(ABSENT)
    assert require('json') is sys.modules['json']          # a present one is just imported


def run_module(tmp_path: Path, switch: str | None) -> subprocess.CompletedProcess:
    """Run pytest over a module needing an absent library and one that does not."""
    module = tmp_path / 'test_needs_absent.py'
    module.write_text(f'from helpers.optional import require\n\nrequire({ABSENT!r})\n\n\n'
                      'def test_never_runs():\n    pass\n')
    (tmp_path / 'test_other.py').write_text('def test_runs():\n    pass\n')
    env = {k: v for k, v in os.environ.items() if k != SWITCH}
    env['PYTHONPATH'] = os.pathsep.join([str(ROOT / 'test'), str(ROOT), env.get('PYTHONPATH', '')])
    if switch is not None:
        env[SWITCH] = switch
    return subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '-rs',
                           '.'], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)


def test_a_whole_run_skips_without_the_switch_and_fails_with_it(tmp_path):
    """What pytest reports, as `colcon test` on a real install and `make test` here see it."""
    done = run_module(tmp_path, None)
    assert done.returncode == 0 and '1 passed, 1 skipped' in done.stdout, done.stdout + done.stderr
    assert f'{ABSENT} is not installed' in done.stdout, done.stdout
    done = run_module(tmp_path, '1')
    assert done.returncode == 2 and '1 error' in done.stdout, done.stdout + done.stderr
    assert f'{SWITCH}=1 requires every test-only library' in done.stdout, done.stdout


def test_ci_sets_the_switch():
    """`make test` (what .ci/run and the README run) and .ci/run itself require every library."""
    makefile = (ROOT / 'Makefile').read_text()
    recipe = makefile[makefile.index('\ntest:'):].split('\n\n')[0]
    assert f'{SWITCH}=1' in recipe and '-m pytest' in recipe, recipe
    ci = (ROOT / '.ci' / 'run').read_text()
    assert f'export {SWITCH}=1' in ci and '\nmake test\n' in ci, ci


def test_every_test_only_import_goes_through_require():
    """A test importing hypothesis, toppra, ... directly would fail to import, not skip."""
    tests = sorted((ROOT / 'test').glob('test_*.py'))
    unguarded = [f'{name} {top}'
                 for top, names in imported_modules(tests, ROOT).items() if top in REASONS
                 for name in sorted(names)
                 if f"require('{top}')" not in (ROOT / name).read_text()]
    assert not unguarded, unguarded
