"""YAML loading with line numbers, and strict typed-section helpers.

``load_yaml(path)`` returns plain Python data and a ``Lines`` object that knows the line
of every mapping key, so errors can say ``rigs/x.yaml:12: ...``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import InputError, choices


@dataclass
class Lines:
    """Line numbers (1-based) of mapping keys, by key path (tuple of keys/indices)."""

    path: str
    by_key: dict[tuple, int] = field(default_factory=dict)

    def of(self, *key) -> int | None:
        """Line of the deepest known prefix of ``key``."""
        k = tuple(key)
        while k:
            if k in self.by_key:
                return self.by_key[k]
            k = k[:-1]
        return self.by_key.get((), None)


def _construct(node: yaml.Node, prefix: tuple, lines: Lines) -> Any:
    if isinstance(node, yaml.MappingNode):
        out: dict = {}
        lines.by_key.setdefault(prefix, node.start_mark.line + 1)
        for knode, vnode in node.value:
            key = yaml.safe_load(yaml.serialize(knode)) if not isinstance(knode, yaml.ScalarNode) else _scalar(knode)
            try:
                hash(key)
            except TypeError:
                raise InputError(f"a mapping key must be a plain value, not a {type(key).__name__}", path=lines.path,
                                 line=knode.start_mark.line + 1) from None
            if key in out:
                raise InputError(f"duplicate key {key!r}", path=lines.path, line=knode.start_mark.line + 1)
            lines.by_key[prefix + (key,)] = knode.start_mark.line + 1
            out[key] = _construct(vnode, prefix + (key,), lines)
        return out
    if isinstance(node, yaml.SequenceNode):
        lines.by_key.setdefault(prefix, node.start_mark.line + 1)
        items = []
        for i, item in enumerate(node.value):
            lines.by_key[prefix + (i,)] = item.start_mark.line + 1
            items.append(_construct(item, prefix + (i,), lines))
        return items
    return _scalar(node)


def _scalar(node: yaml.Node) -> Any:
    loader = yaml.SafeLoader("")
    try:
        return loader.construct_object(node, deep=True)
    finally:
        loader.dispose()


def parse_yaml(text: str, path: str) -> tuple[Any, Lines]:
    """Parse YAML text; errors become :class:`InputError` with the line."""
    lines = Lines(path=path)
    try:
        return _parse(text, path, lines)
    except RecursionError:
        raise InputError("malformed YAML: nested too deeply (or a recursive alias)", path=path) from None


def _parse(text: str, path: str, lines: Lines) -> tuple[Any, Lines]:
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        raise InputError(f"malformed YAML: {exc.problem or exc.context}", path=path, line=line) from None
    except yaml.YAMLError as exc:
        raise InputError(f"malformed YAML: {exc}", path=path) from None
    if node is None:
        return None, lines
    try:
        return _construct(node, (), lines), lines
    except yaml.YAMLError as exc:
        raise InputError(f"malformed YAML: {exc}", path=path) from None


def load_yaml(path: str | Path) -> tuple[Any, Lines]:
    """Read and parse a YAML file; a missing or unreadable file is an :class:`InputError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("file not found", path=str(p)) from None
    except IsADirectoryError:
        raise InputError("is a folder, not a file", path=str(p)) from None
    except PermissionError:
        raise InputError("cannot read file (permission denied)", path=str(p)) from None
    except UnicodeDecodeError:
        raise InputError("not a text (UTF-8) file", path=str(p)) from None
    except OSError as exc:
        raise InputError(f"cannot read file: {exc.strerror}", path=str(p)) from None
    return parse_yaml(text, str(p))


def check_keys(section: Any, valid: set[str] | dict, lines: Lines, *where, what: str = "key",
               error=InputError) -> dict:
    """Require ``section`` to be a mapping whose keys are all in ``valid``."""
    if not isinstance(section, dict):
        raise error(f"{'.'.join(map(str, where)) or 'document'} must be a mapping, got {type(section).__name__}",
                    path=lines.path, line=lines.of(*where))
    for k in section:
        if k not in valid:
            raise error(f"unknown {what} {k!r}" + (f" in {'.'.join(map(str, where))}" if where else "")
                        + f"; valid: {choices(valid)}", path=lines.path, line=lines.of(*where, k))
    return section


def as_number(value: Any, lines: Lines, *where, positive: bool = False, nonneg: bool = False,
              error=InputError) -> float:
    """A finite real number (bool rejected), optionally > 0 or >= 0."""
    name = ".".join(map(str, where))
    if isinstance(value, str):
        # YAML 1.1 (PyYAML) reads 1e6 and 1.0e6 as strings: accept what float() reads
        try:
            value = float(value.strip())
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise error(f"{name} must be a number, got {value!r}", path=lines.path, line=lines.of(*where))
    x = float(value)
    if not math.isfinite(x):
        raise error(f"{name} must be finite, got {value!r}", path=lines.path, line=lines.of(*where))
    if positive and x <= 0:
        raise error(f"{name} must be > 0, got {value!r}", path=lines.path, line=lines.of(*where))
    if nonneg and x < 0:
        raise error(f"{name} must be >= 0, got {value!r}", path=lines.path, line=lines.of(*where))
    return x


def as_vector(value: Any, n: int, lines: Lines, *where, error=InputError) -> list[float]:
    """A list of ``n`` finite numbers."""
    name = ".".join(map(str, where))
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise error(f"{name} must be a list of {n} numbers, got {value!r}", path=lines.path,
                    line=lines.of(*where))
    return [as_number(v, lines, *where, i, error=error) for i, v in enumerate(value)]
