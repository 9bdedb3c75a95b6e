"""The layers of the product import only downwards, and no two modules import each other.

modelica/ -> fmus/ -> cosim/ -> hardware_io/ (README, "The shape of the system"): fmus imports
nothing from cosim or hardware_io, cosim nothing from hardware_io. An import cycle between
modules (even through a function-level import) is a design knot: one of them holds what
belongs to the other (the bridge's log columns lived in bridge.py and log.py read them there).
"""
from __future__ import annotations

import ast
import subprocess

from tests.conftest import ROOT

LAYERS = ("fmus", "cosim", "hardware_io")  # each may import those before it, never after


def _module_name(path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    parts = parts if parts[0] == "ip3d" else ("ip3d", *parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, dict[str, int]]:
    """Module -> {imported product module: line}, for every import anywhere in the module."""
    listed = subprocess.run(["git", "ls-files", *(f"{p}/*.py" for p in ("ip3d", *LAYERS))], cwd=ROOT,
                            capture_output=True, text=True, check=True).stdout.split()
    modules = {_module_name(ROOT / name): ROOT / name for name in listed}
    graph = {}
    for name, path in modules.items():
        edges = {}
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                candidates = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            elif isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                continue
            edges.update({c: node.lineno for c in candidates if c in modules and c != name})
        graph[name] = edges
    return graph


def _layer(module: str) -> int | None:
    part = module.split(".")[1] if module.count(".") else None
    return LAYERS.index(part) if part in LAYERS else None


def test_each_layer_imports_only_the_layers_below_it():
    graph = _import_graph()
    assert "ip3d.hardware_io.bridge" in graph and "ip3d.fmus.build" in graph
    upwards = [f"{a} (line {line}) imports {b}" for a, edges in graph.items() for b, line in edges.items()
               if _layer(a) is not None and _layer(b) is not None and _layer(b) > _layer(a)]
    assert not upwards, "\n".join(upwards)


def test_no_two_modules_import_each_other_even_through_others():
    graph = _import_graph()
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(module):  # Tarjan's strongly connected components
        index[module] = low[module] = len(index)
        stack.append(module)
        on_stack.add(module)
        for other in graph[module]:
            if other not in index:
                visit(other)
                low[module] = min(low[module], low[other])
            elif other in on_stack:
                low[module] = min(low[module], index[other])
        if low[module] == index[module]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == module:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for module in graph:
        if module not in index:
            visit(module)
    assert not cycles, f"modules that import each other: {cycles}"
