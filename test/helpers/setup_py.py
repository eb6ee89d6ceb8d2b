"""What setup.py installs, read from its source."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def console_scripts() -> set[str]:
    """Return the console scripts setup.py installs."""
    tree = ast.parse((ROOT / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    return {ast.literal_eval(item).split('=')[0].strip() for item in value.elts}
    raise AssertionError('setup.py has no console_scripts')
