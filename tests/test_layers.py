"""Package boundaries: no import cycle between modules, and no package imports one above it.

The order (lowest first) is the one docs/CONTRACTS.md states. Imports inside functions count too:
a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import get_args

import graspnerf_cli

LAYERS = [
    "common",
    "sim",
    "data",
    "model",
    "training",
    "baselines",
    "inference",
    "grasping",
    "models",
    "presets",
    "reporting",
    "commands",
    "cli",
    "__main__",
]
ROOT = Path(graspnerf_cli.__file__).parent


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(("graspnerf_cli", *parts))] = path
    return out


def _imports(mods: dict[str, Path]) -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {}
    for name, path in mods.items():
        pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    target = ".".join(base) + (f".{node.module}" if node.module else "")
                else:
                    target = node.module or ""
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    found.add(sub if sub in mods else target)
            elif isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
        edges[name] = {t for t in found if t in mods and t != name}
    return edges


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if len(parts) == 1:
        return None  # graspnerf_cli/__init__.py (the version): importable from anywhere
    return LAYERS.index(parts[1])


def test_every_package_has_a_layer() -> None:
    assert {m.split(".")[1] for m in _modules() if "." in m} <= set(LAYERS)


def test_no_import_from_a_lower_package_into_a_higher_one() -> None:
    bad = []
    for a, targets in _imports(_modules()).items():
        for b in targets:
            la, lb = _layer(a), _layer(b)
            if la is not None and lb is not None and lb > la:
                bad.append(f"{a} imports {b}")
    assert not bad, "\n".join(sorted(bad))


def test_no_module_import_cycle() -> None:
    edges = _imports(_modules())
    state: dict[str, int] = {}
    cycles = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(edges[node]):
            if state.get(nxt) == 1:
                cycles.append(
                    " -> ".join(stack[stack.index(nxt) :] + [node, nxt]) if nxt in stack else f"{node} -> {nxt}"
                )
            elif nxt not in state:
                visit(nxt, [*stack, node])
        state[node] = 2

    for node in sorted(edges):
        if node not in state:
            visit(node, [])
    assert not cycles, "\n".join(cycles)


def test_the_search_never_imports_its_evaluation() -> None:
    edges = _imports(_modules())
    bad = [
        f"{a} imports {b}"
        for a, targets in edges.items()
        if a.startswith("graspnerf_cli.grasping.search")
        for b in targets
        if b.startswith("graspnerf_cli.grasping.evaluation")
    ]
    assert not bad, "\n".join(sorted(bad))


def test_method_registry_names_the_configs_methods() -> None:
    from graspnerf_cli.grasping.search.config import Method
    from graspnerf_cli.grasping.search.methods import METHODS

    assert tuple(METHODS) == get_args(Method)


def test_no_private_name_is_imported_across_modules() -> None:
    bad = []
    for name, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("graspnerf_cli")):
                bad += [f"{name} imports {a.name}" for a in node.names if a.name.startswith("_") and a.name[1] != "_"]
    assert not bad, "\n".join(sorted(bad))


def test_modules_and_functions_stay_small() -> None:
    """At most 500 lines a module and 80 a function: a longer one is split by what its parts do."""
    long = []
    for name, path in _modules().items():
        text = path.read_text(encoding="utf-8")
        if text.count("\n") > 500:
            long.append(f"{name}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.end_lineno - node.lineno >= 80:
                long.append(f"{name}.{node.name}: {node.end_lineno - node.lineno + 1} lines")
    assert not long, "\n".join(sorted(long))
