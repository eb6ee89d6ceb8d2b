"""What the tree imports: every import of a set of files, by top-level module."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Iterable


def imported_modules(paths: Iterable[Path], root: Path) -> dict[str, set[str]]:
    """Top-level module -> files (relative to ``root``) importing it.

    Every import counts, also those in functions and try blocks; relative imports do not.
    """
    found: dict[str, set[str]] = {}
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split('.')[0], set()).add(str(path.relative_to(root)))
    return found
