"""The import contract: the layers of ``model``, ``model`` away from ``server``, no cycles.

Every import statement of ``model/`` and ``server/`` is read with :mod:`ast`, those inside
functions included (a lazy import is still a dependency), and resolved to the module it
names. The rules, from the README's layout:

- ``model`` is layered; a module imports only from its own layer or a lower one:
  cli > reports > gap | analysis > identification > data > sim > runtime > core.
  Layers joined by ``|`` are independent: neither imports the other.
- ``model`` never imports ``server`` nor a web package; no module of ``model`` imports the
  ``model`` facade (``model/__init__.py``, which re-exports the public API for users).
- The CLI and the reports are leaves: nothing else in ``model`` imports them.
- No import cycle among the modules of ``model`` and ``server``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: top to bottom; a tuple is one layer of independent siblings
LAYERS = ["model.cli", "model.reports", ("model.gap", "model.analysis"),
          "model.identification", "model.data", "model.sim", "model.runtime", "model.core"]
WEB = ("server", "fastapi", "uvicorn", "starlette", "viser", "pydantic")


def _modules() -> dict[str, Path]:
    mods = {}
    for top in ("model", "server"):
        for f in sorted((ROOT / top).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = f
    return mods


MODULES = _modules()


def _resolve(module: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(module: str, path: Path) -> set[str]:
    """Every module ``module`` imports (``from pkg import sub`` counts as ``pkg.sub``)."""
    is_pkg = path.name == "__init__.py"
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, is_pkg, node)
            subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in MODULES]
            out.update(subs if len(subs) == len(node.names) else [target, *subs])
    return out


def layer_of(module: str) -> int | None:
    for i, layer in enumerate(LAYERS):
        for pkg in (layer if isinstance(layer, tuple) else (layer,)):
            if module == pkg or module.startswith(pkg + "."):
                return i
    return None


def _package(module: str) -> str:
    return ".".join(module.split(".")[:2])


def violations(graph: dict[str, set[str]]) -> list[str]:
    """The contract's breaches in an import graph {module: imported modules}."""
    bad = []
    for mod, deps in sorted(graph.items()):
        if not mod.startswith("model"):
            continue
        for dep in sorted(deps):
            if dep.split(".")[0] in WEB:
                bad.append(f"{mod} imports {dep}: model never imports server or web packages")
            elif dep == "model" and mod != "model":
                bad.append(f"{mod} imports the model facade; import the module that holds it")
            elif mod != "model" and dep.startswith("model."):
                lm, ld = layer_of(mod), layer_of(dep)
                if lm is None or ld is None:
                    bad.append(f"{mod} -> {dep}: a module outside every layer (add it to LAYERS)")
                elif ld < lm:
                    bad.append(f"{mod} imports {dep}, a layer above it")
                elif ld == lm and _package(mod) != _package(dep):
                    bad.append(f"{mod} imports {dep}: independent siblings of one layer")
    return bad


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), i.e. import cycles."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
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
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _graph() -> dict[str, set[str]]:
    graph = {m: imports_of(m, p) for m, p in MODULES.items()}
    # a package's __init__ re-exporting its own submodules is not a dependency of theirs
    return {m: {d for d in deps if not (d.startswith(m + ".") and m != "model")}
            if MODULES[m].name == "__init__.py" else deps for m, deps in graph.items()}


def test_every_model_module_is_in_a_layer():
    strays = [m for m in MODULES if m.startswith("model.") and layer_of(m) is None]
    assert not strays, f"modules outside the layers {LAYERS}: {strays}"


def test_model_imports_only_downwards_and_never_the_server():
    bad = violations(_graph())
    assert not bad, "import contract broken:\n  " + "\n  ".join(bad)


def test_no_import_cycles():
    found = cycles(_graph())
    assert not found, f"import cycles: {found}"


def test_the_cli_and_the_reports_are_leaves():
    graph = _graph()
    for leaf, above in (("model.cli", ()), ("model.reports", ("model.cli",))):
        users = sorted(m for m, deps in graph.items() if m.startswith("model.")
                       and not m.startswith((leaf, *above))
                       and any(d.startswith(leaf) for d in deps))
        assert not users, f"{leaf} is imported by {users}"


@pytest.mark.parametrize("src, expect", [
    ("from ..gap.diagnosis import diagnose", "a layer above it"),        # sim -> gap
    ("from ..analysis.sweep import sweep", "a layer above it"),
    ("import server.store", "never imports server"),
    ("from .. import default_params", "facade"),
])
def test_the_contract_catches_a_violating_import(src, expect):
    """The checker itself: an upward, a server and a facade import in model.sim are caught."""
    node = ast.parse(src).body[0]
    graph = {"model.sim.simulate": set()}
    if isinstance(node, ast.ImportFrom):
        graph["model.sim.simulate"].add(_resolve("model.sim.simulate", False, node))
    else:
        graph["model.sim.simulate"].update(a.name for a in node.names)
    assert any(expect in v for v in violations(graph))


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
