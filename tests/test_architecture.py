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
- The server calls the model through one thin layer, ``server.bridge``: other server modules
  import from ``model`` only its errors, its constants and the trial type the store keeps
  (``SERVER_MAY_IMPORT``); ``server.cli`` extends the model's command line.
- No import cycle among the modules of ``model`` and ``server`` (a package's ``__init__``
  counts as a module: a submodule importing its own package's facade is a cycle).
- ``model.gap`` has three rooms (``GAP_ROOMS``): the self-check may import the diagnosis
  and discovery, never the other way round; of the diagnosis only its driver
  (``model.gap.pipeline.diagnosis``) imports discovery, the stage it runs, and discovery
  never imports the driver; nothing but the package's facade sits outside the rooms.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: top to bottom; a tuple is one layer of independent siblings
#: (model.foreign, the bench emulator written apart from the model, sits beside the bottom
#: layer: as an independent sibling of model.core it may import nothing of the model)
LAYERS = ["model.cli", "model.reports", ("model.gap", "model.analysis"),
          "model.identification", "model.data", "model.sim", "model.runtime",
          ("model.core", "model.foreign")]
WEB = ("server", "fastapi", "uvicorn", "starlette", "viser", "pydantic")
#: what server modules other than the bridge may import from model
SERVER_MAY_IMPORT = ("model.core.errors", "model.core.configs", "model.data.trials")
SERVER_MODEL_LAYER = ("server.bridge", "server.cli")
#: the rooms of model.gap, and which other rooms each may import
GAP_ROOMS = {"model.gap.pipeline": (),
             "model.gap.discovery": ("model.gap.pipeline",),
             "model.gap.selfcheck": ("model.gap.pipeline", "model.gap.discovery")}
GAP_DRIVER = "model.gap.pipeline.diagnosis"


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
    return {m: imports_of(m, p) for m, p in MODULES.items()}


def server_violations(graph: dict[str, set[str]]) -> list[str]:
    """Server modules other than the model layer that import more of model than allowed."""
    return [f"{mod} imports {dep}: go through server.bridge"
            for mod, deps in sorted(graph.items())
            if mod.startswith("server") and mod not in SERVER_MODEL_LAYER
            for dep in sorted(deps)
            if (dep == "model" or dep.startswith("model.")) and dep not in SERVER_MAY_IMPORT]


def _room(module: str) -> str | None:
    return next((r for r in GAP_ROOMS if module == r or module.startswith(r + ".")), None)


def gap_room_violations(graph: dict[str, set[str]]) -> list[str]:
    """Imports between the rooms of model.gap that the rooms' order forbids."""
    bad = []
    for mod, deps in sorted(graph.items()):
        room = _room(mod)
        if room is None:
            if mod.startswith("model.gap.") and mod != "model.gap":
                bad.append(f"{mod}: a gap module outside the rooms {sorted(GAP_ROOMS)}")
            continue
        for dep in sorted(deps):
            there = _room(dep)
            if there is None or there == room:
                continue
            if there not in GAP_ROOMS[room] and not (mod == GAP_DRIVER
                                                     and there == "model.gap.discovery"):
                bad.append(f"{mod} imports {dep}: {room} may not import {there}")
            elif room == "model.gap.discovery" and dep == GAP_DRIVER:
                bad.append(f"{mod} imports {dep}: the driver runs discovery, not the reverse")
    return bad


def test_every_model_module_is_in_a_layer():
    strays = [m for m in MODULES if m.startswith("model.") and layer_of(m) is None]
    assert not strays, f"modules outside the layers {LAYERS}: {strays}"


def test_model_imports_only_downwards_and_never_the_server():
    bad = violations(_graph())
    assert not bad, "import contract broken:\n  " + "\n  ".join(bad)


def test_the_server_reaches_the_model_through_the_bridge():
    bad = server_violations(_graph())
    assert not bad, "\n  ".join(["server imports around the bridge:", *bad])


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


def test_the_gap_rooms_import_in_order():
    bad = gap_room_violations(_graph())
    assert not bad, "gap rooms:\n  " + "\n  ".join(bad)


def test_the_gap_room_check_catches_a_backward_import():
    graph = {"model.gap.pipeline.scores": {"model.gap.selfcheck.cases"},
             "model.gap.pipeline.diagnosis": {"model.gap.discovery.stage"},
             "model.gap.pipeline.choice": {"model.gap.discovery.findings"},
             "model.gap.discovery.stage": {"model.gap.pipeline.diagnosis"},
             "model.gap.selfcheck.matrix": {"model.gap.pipeline.diagnosis"},
             "model.gap.stray": set()}
    assert gap_room_violations(graph) == [
        "model.gap.discovery.stage imports model.gap.pipeline.diagnosis: the driver runs "
        "discovery, not the reverse",
        "model.gap.pipeline.choice imports model.gap.discovery.findings: model.gap.pipeline "
        "may not import model.gap.discovery",
        "model.gap.pipeline.scores imports model.gap.selfcheck.cases: model.gap.pipeline may "
        "not import model.gap.selfcheck",
        "model.gap.stray: a gap module outside the rooms ['model.gap.discovery', "
        "'model.gap.pipeline', 'model.gap.selfcheck']"]


@pytest.mark.parametrize("src, expect", [
    ("from ..gap.pipeline.diagnosis import diagnose", "a layer above it"),        # sim -> gap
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


def test_imports_are_read_from_source_in_every_form(tmp_path):
    """Relative, aliased, package-level and lazy (in-function) imports are all resolved."""
    src = tmp_path / "fake.py"
    src.write_text("import numpy as np\n"
                   "from . import integrate\n"
                   "from ..core import layout as L\n"
                   "import model.data.trials as tr\n"
                   "def later():\n"
                   "    from ..gap.pipeline.diagnosis import diagnose\n"
                   "    from .. import default_params\n")
    deps = imports_of("model.sim.fake", src)
    assert {"numpy", "model.sim.integrate", "model.core.layout", "model.data.trials",
            "model.gap.pipeline.diagnosis", "model"} <= deps
    bad = violations({"model.sim.fake": deps})
    assert any("model.gap.pipeline.diagnosis, a layer above" in v for v in bad)
    assert any("facade" in v for v in bad)


def test_a_server_module_importing_the_model_directly_is_caught():
    graph = {"server.routes.trials": {"model.core.configs", "model.data.trials"},
             "server.jobs": {"model.identification.fit"}, "server.bridge": {"model.gap"}}
    assert server_violations(graph) == [
        "server.jobs imports model.identification.fit: go through server.bridge"]


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
