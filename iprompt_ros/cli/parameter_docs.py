"""The docs' parameter tables, generated from the declarations, and the checks that keep them.

The checks keep the declarations, ``config/`` and the docs in step.

A doc holds a generated table between two markers::

    <!-- parameters: harvester_sim_node, changeable -->
    ...
    <!-- end of parameters -->

(the key names a node, optionally ``, changeable`` for its parameters that may change at run time).
Rewrite every such table with ``python -m iprompt_ros.cli.parameter_docs``; ``--check`` only says
which are stale. ``test/test_declarations.py`` fails on a stale table, on a declared parameter
without a value in ``config/`` or a row in the docs, and on a value in ``config/`` that nothing
declares.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from iprompt_ros.bag.params import RECORDER_NODE
from iprompt_ros.cli.arguments import ArgumentParser
from iprompt_ros.config.declarations import (NodeDeclaration, ParameterSet, Spec,
                                             load_parameter_file)
from iprompt_ros.config.params import ALLOCATOR_NODE, PLANNER_NODE
from iprompt_ros.config.resources import share_dir
from iprompt_ros.sim.params import SIM_NODE

#: Every node of the package, by name.
NODES: dict[str, NodeDeclaration] = {d.node: d for d in (PLANNER_NODE, SIM_NODE, RECORDER_NODE,
                                                         ALLOCATOR_NODE)}
#: A generated block of a doc: its key, its text.
BLOCK = re.compile(r'(<!-- parameters: (?P<key>[^>]*?) -->\n)(?P<body>.*?)'
                   r'(<!-- end of parameters -->)', re.DOTALL)


def _cell(text: str) -> str:
    return text.replace('|', '\\|').replace('<', '&lt;').replace('>', '&gt;')


def _literal(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return repr(value) if value == '' else value
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_literal(v) for v in value) + ']'
    return str(value)


def markdown_table(specs: Iterable[Spec], values: Mapping[str, Any], short: bool = False) -> str:
    """Return a markdown table of parameters and their values in ``config/``.

    ``short``: name, value, range and meaning only.
    """
    if short:
        lines = ['| Parameter | Default | Range | Meaning |', '|---|---|---|---|']
        lines += [f'| `{s.name}` | `{_literal(values[s.name])}` | {_cell(s.range_text())} | '
                  f'{_cell(s.description)} |' for s in specs]
        return '\n'.join(lines)
    lines = ['| Parameter | Type | Default | Range | Read-only | Description |',
             '|---|---|---|---|---|---|']
    lines += [f'| `{s.name}` | {s.type_name} | `{_literal(values[s.name])}` | '
              f'{_cell(s.range_text())} | {"yes" if s.read_only else ""} | '
              f'{_cell(s.description)} |' for s in specs]
    return '\n'.join(lines)


def node_tables(declaration: NodeDeclaration, values: Mapping[str, Any] | None = None) -> str:
    """Every parameter of one node: a table per group, each saying which file holds its values."""
    values = declaration.defaults() if values is None else values
    blocks = []
    for part in declaration.parts:
        by_group: dict[str, list[Spec]] = {}
        for spec in part.specs():
            by_group.setdefault(spec.name.rpartition('.')[0], []).append(spec)
        for group, members in by_group.items():
            title = f'`{group}.*`' if group else 'Node settings'
            blocks.append(f'#### {title} (`config/{part.kind.CONFIG}`)\n\n'
                          + markdown_table(members, values))
    return '\n\n'.join(blocks)


def block(key: str, nodes: Mapping[str, NodeDeclaration] = NODES,
          config_dir: Path | None = None) -> str:
    """Return the generated text of the block ``key`` (``node`` or ``node, changeable``)."""
    name, _, which = (part.strip() for part in key.partition(','))
    if name not in nodes:
        raise KeyError(f'no node {name!r} (nodes: {", ".join(nodes)})')
    declaration = nodes[name]
    values = declaration.defaults(config_dir)
    if which == 'changeable':
        changeable = [s for s in declaration.specs() if not s.read_only]
        return markdown_table(changeable, values, short=True)
    if which:
        raise KeyError(f'unknown table {which!r} of {name} (only "changeable")')
    return node_tables(declaration, values)


def regenerate(text: str, nodes: Mapping[str, NodeDeclaration] = NODES,
               config_dir: Path | None = None) -> str:
    """``text`` with every generated block rewritten."""
    return BLOCK.sub(lambda m: m.group(1) + block(m.group('key'), nodes, config_dir) + '\n'
                     + m.group(4), text)


def documented(text: str) -> dict[str, set[str]]:
    """Block key -> the parameter names in the first column of its tables."""
    found: dict[str, set[str]] = {}
    for match in BLOCK.finditer(text):
        names = found.setdefault(match.group('key'), set())
        for line in match.group('body').splitlines():
            cells = [c.strip() for c in line.split('|')]
            if len(cells) > 2 and cells[1].startswith('`') and cells[1].endswith('`'):
                names.add(cells[1].strip('`'))
    return found


def docs_problems(docs: Mapping[str, str], nodes: Mapping[str, NodeDeclaration] = NODES,
                  config_dir: Path | None = None) -> list[str]:
    """Return what is wrong with the docs ``docs`` (name -> text).

    A problem is a node without a full table, a declared parameter missing from it, a row nothing
    declares, or a block out of date.
    """
    problems = []
    tables = {key: (name, names) for name, text in docs.items()
              for key, names in documented(text).items()}
    for node, declaration in nodes.items():
        if node not in tables:
            problems.append(f'no doc has the table of {node} (<!-- parameters: {node} -->)')
            continue
        where, names = tables[node]
        problems += [f'{where}: {node} parameter {n} is declared but not in its table'
                     for n in sorted(declaration.names() - names)]
        problems += [f'{where}: {node} has no parameter {n}, which its table lists'
                     for n in sorted(names - declaration.names())]
    for name, text in docs.items():
        if regenerate(text, nodes, config_dir) != text:
            problems.append(f'{name}: a parameter table is out of date '
                            '(python -m iprompt_ros.cli.parameter_docs)')
    return problems


def config_problems(nodes: Mapping[str, NodeDeclaration] = NODES,
                    config_dir: Path | None = None) -> list[str]:
    """Return what is wrong with the parameter files of ``config_dir``.

    ``config_dir`` defaults to the bundled ``config/``. A problem is a declared parameter without a
    value, a value nothing declares, or a file no declaration names.
    """
    config_dir = config_dir or share_dir() / 'config'
    kinds: dict[str, set[type[ParameterSet]]] = {}
    for declaration in nodes.values():
        for part in declaration.parts:
            kinds.setdefault(part.kind.CONFIG, set()).add(part.kind)
    problems = []
    for path in sorted(config_dir.glob('*.yaml')):
        if path.name not in kinds:
            problems.append(f'config/{path.name}: no declaration holds its values here')
            continue
        values = set(load_parameter_file(path, ''))
        declared = {s.name for kind in kinds[path.name] for s in kind.specs()}
        problems += [f'config/{path.name}: {n} is declared but has no value here'
                     for n in sorted(declared - values)]
        problems += [f'config/{path.name}: {n} is not declared by any node'
                     for n in sorted(values - declared)]
    problems += [f'config/{name}: missing' for name in sorted(kinds)
                 if not (config_dir / name).is_file()]
    return problems


def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(prog='python -m iprompt_ros.cli.parameter_docs',
                            description='Rewrite the parameter tables of docs/*.md from '
                                        'the declarations and config/.')
    parser.add_argument('--check', action='store_true', help='only say which docs are stale')
    args = parser.parse_args(argv)
    stale = []
    for path in sorted((share_dir() / 'docs').glob('*.md')):
        text = path.read_text()
        updated = regenerate(text)
        if updated != text:
            stale.append(path.name)
            if not args.check:
                path.write_text(updated)
    verb = 'stale' if args.check else 'rewritten'
    print(f'{verb}: {", ".join(stale)}' if stale else 'every parameter table is up to date')
    return 1 if args.check and stale else 0


if __name__ == '__main__':
    sys.exit(main())
