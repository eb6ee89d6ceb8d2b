"""Reading YAML files given by users, within bounds of size, depth and aliases; no ROS.

``yaml.safe_load`` constructs no arbitrary objects, but is unbounded otherwise: a FIFO given as the file
hangs the reader, deep nesting (``[[[[...``) exhausts Python's recursion limit, and a few kilobytes of
nested aliases (a "billion laughs") describe a document of billions of nodes, whose traversal froze the
simulation for minutes. :func:`load_yaml_file` refuses each before it costs anything:

* only regular files, at most ``max_bytes``, UTF-8;
* nodes nested at most ``max_depth`` deep, at most ``max_aliases`` aliases, and at most ``max_nodes`` nodes
  in the document once every alias is expanded (counted on the composed graph, each node once: cheap).
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from iprompt_ros.errors import IPrompError


@dataclass(frozen=True)
class YamlLimits:
    """Bounds on a YAML file (see the module docstring)."""

    max_bytes: int = 1 << 20
    max_depth: int = 32
    max_aliases: int = 256
    max_nodes: int = 200_000


#: The bounds used where none are given.
DEFAULT_LIMITS = YamlLimits()


class YamlLimitError(IPrompError):
    """A YAML file is not a regular file, too big, not UTF-8, not YAML, or beyond one of the bounds."""


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that counts depth and aliases while composing, before anything is constructed."""

    def __init__(self, stream: str, limits: YamlLimits) -> None:
        super().__init__(stream)
        self._limits, self._depth, self._aliases = limits, 0, 0

    def compose_node(self, parent, index):  # noqa: ANN001, ANN201 - PyYAML's signature
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > self._limits.max_aliases:
                raise YamlLimitError(f'more than {self._limits.max_aliases} aliases')
        self._depth += 1
        if self._depth > self._limits.max_depth:
            raise YamlLimitError(f'nested more than {self._limits.max_depth} levels deep')
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    return []


def _expanded_size(node: yaml.Node, limit: int) -> int:
    """Nodes of the document under ``node`` with every alias expanded, counting each distinct node once
    (iteratively: no recursion); stops counting above ``limit``. YamlLimitError for an alias inside its
    own anchor (a recursive document, which no reader of ours can walk)."""
    sizes: dict[int, int] = {}
    open_nodes: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(node, False)]
    while stack:
        current, finished = stack.pop()
        key = id(current)
        if finished:
            open_nodes.discard(key)
            sizes[key] = min(limit + 1, 1 + sum(sizes[id(child)] for child in _children(current)))
            continue
        if key in sizes:
            continue
        if key in open_nodes:
            raise YamlLimitError('an alias refers to a node that contains it (a recursive document)')
        open_nodes.add(key)
        stack.append((current, True))
        for child in _children(current):
            if id(child) in open_nodes:
                raise YamlLimitError('an alias refers to a node that contains it (a recursive document)')
            if id(child) not in sizes:
                stack.append((child, False))
    return sizes[id(node)]


def _describe(exc: yaml.YAMLError) -> str:
    """A YAML error in one line: what is wrong and where (PyYAML's own text spans several lines)."""
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem:
        mark = exc.problem_mark
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''
        return ' '.join(part for part in (exc.context, exc.problem) if part) + where
    return ' '.join(str(exc).split())


def load_yaml(text: str, limits: YamlLimits = DEFAULT_LIMITS) -> Any:
    """``yaml.safe_load(text)`` within ``limits``; YamlLimitError (one line) otherwise."""
    if len(text.encode('utf-8', errors='replace')) > limits.max_bytes:
        raise YamlLimitError(f'larger than {limits.max_bytes} bytes')
    loader = _BoundedLoader(text, limits)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        size = _expanded_size(node, limits.max_nodes)
        if size > limits.max_nodes:
            raise YamlLimitError(f'more than {limits.max_nodes} nodes once its aliases are expanded')
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        raise YamlLimitError(f'not YAML: {_describe(exc)}') from None
    except RecursionError:          # a bound below the recursion limit should prevent it; still one line
        raise YamlLimitError('nested too deeply') from None
    finally:
        loader.dispose()


def read_text_file(path: str | os.PathLike, max_bytes: int = DEFAULT_LIMITS.max_bytes) -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes``; YamlLimitError (one line) otherwise.

    A FIFO, a device or a directory is refused before it is read (opening a FIFO waits for a writer).
    """
    path = Path(path)
    try:
        kind = os.stat(path).st_mode
    except OSError as exc:
        raise YamlLimitError(f'{path}: cannot read: {exc.strerror or exc}') from None
    if not stat.S_ISREG(kind):
        what = 'a directory' if stat.S_ISDIR(kind) else 'not a regular file (a FIFO, socket or device)'
        raise YamlLimitError(f'{path}: {what}')
    try:
        # O_NONBLOCK: should the path turn into a FIFO after the check, opening it still does not wait.
        descriptor = os.open(path, os.O_RDONLY | getattr(os, 'O_NONBLOCK', 0))
        with os.fdopen(descriptor, 'rb') as file:
            if not stat.S_ISREG(os.fstat(file.fileno()).st_mode):
                raise YamlLimitError(f'{path}: not a regular file')
            data = file.read(max_bytes + 1)
    except OSError as exc:
        raise YamlLimitError(f'{path}: cannot read: {exc.strerror or exc}') from None
    if len(data) > max_bytes:
        raise YamlLimitError(f'{path}: larger than {max_bytes} bytes')
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise YamlLimitError(f'{path}: not UTF-8 text (byte {exc.start})') from None


def load_yaml_file(path: str | os.PathLike, limits: YamlLimits = DEFAULT_LIMITS) -> Any:
    """The YAML document of a regular file, within ``limits``; YamlLimitError naming the file otherwise."""
    text = read_text_file(path, limits.max_bytes)
    try:
        return load_yaml(text, limits)
    except YamlLimitError as exc:
        raise YamlLimitError(f'{path}: {exc}') from None
