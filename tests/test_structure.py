"""The package's shape: no function longer than :data:`MAX_FUNCTION_LINES`, and no import
cycle among animtool's modules (each module can be read and tested after the ones it
imports). Read from the source with :mod:`ast`: nothing is imported or run."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "animtool"
MAX_FUNCTION_LINES = 80
"""A function longer than this no longer fits on a screen with its docstring: split it."""


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        rel = p.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def long_functions(max_lines: int = MAX_FUNCTION_LINES) -> list[str]:
    """``module:line name (n lines)`` for every function or method over ``max_lines``."""
    found = []
    for name, path in _modules().items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > max_lines:
                    found.append(f"{name}:{node.lineno} {node.name} ({n} lines)")
    return found


def _imported(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The animtool modules ``name`` imports (at any depth of its code: a function-level
    import is an edge too)."""
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                pkg = base[: len(base) - (node.level - 1)]
                mod = ".".join(pkg + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        for t in targets:
            while t and t not in modules:
                t = t.rpartition(".")[0]
            if t and t != name and t.startswith("animtool"):
                out.add(t)
    return out


def import_cycles() -> list[list[str]]:
    """Every strongly connected set of more than one module in the import graph
    (Tarjan), each as a sorted list; a package's ``__init__`` importing its own
    submodules is not counted (importing a submodule runs the package first anyway)."""
    modules = _modules()
    graph = {m: {t for t in _imported(m, p, modules) if not (p.name == "__init__.py" and t.startswith(m + "."))}
             for m, p in modules.items()}
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for m in graph:
        if m not in index:
            visit(m)
    return cycles


def test_no_function_over_80_lines():
    assert long_functions() == []


def test_no_import_cycle():
    assert import_cycles() == []


def test_the_checks_find_what_they_look_for(tmp_path):
    """The AST walk counts a function's lines and sees a cycle (not a test that cannot fail)."""
    src = "def f():\n" + "    x = 1\n" * 90
    fn = ast.parse(src).body[0]
    assert fn.end_lineno - fn.lineno + 1 == 91
    modules = {"animtool.a": tmp_path / "a.py", "animtool.b": tmp_path / "b.py"}
    (tmp_path / "a.py").write_text("from . import b\n")
    (tmp_path / "b.py").write_text("def g():\n    from .a import h\n")
    assert _imported("animtool.a", modules["animtool.a"], modules) == {"animtool.b"}
    assert _imported("animtool.b", modules["animtool.b"], modules) == {"animtool.a"}
