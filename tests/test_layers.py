"""The package's layers hold: imports point down only, no module imports itself through
others, and imports sit at the top of a module unless a comment says why not.

Read statically (``ast`` over every module, module-level and function-level imports
alike), so an import hidden inside a function counts as much as one at the top.

Ranks, lowest first (docs/concepts/architecture.md, "Layers"); a module may import a module of
a lower rank or of its own layer (the same subpackage or file). Layers of one rank are
siblings and do not import each other (``data`` and ``evaluation``; ``geometry``,
``fileio``, ``provenance``, ``resources`` and ``models``). ``cli`` is the entry point above
``apps``.
"""

from __future__ import annotations

import ast
import functools
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "handover_drake"

RANKS = {
    PACKAGE: 0,  # the package's __init__: its version only
    "errors": 0,
    "geometry": 1,
    "fileio": 1,
    "provenance": 1,
    "resources": 1,
    "models": 1,
    "ds": 2,
    "logs": 2,
    "data": 3,
    "evaluation": 3,
    # the rival giver policies: pure code fitted to the demonstrations (imports ``data``)
    "policies": 4,
    "systems": 5,
    "scenario": 6,
    "hardware": 7,
    "apps": 8,
    "cli": 9,
}

#: Inside ``scenario``: the settings and their plant-free checks, below the station and the
#: wiring, below the controllers' parts, below the two controllers, below the builder, below
#: the simulation and what judges a run, below the replay. A module may import modules of a
#: lower sub-rank only (or of its own, for modules of one job split in two).
SCENARIO_RANKS = {
    "__init__": 0, "config": 0, "checks": 0, "faults": 0, "frames": 0, "objects": 0,
    "yaml_text": 0, "presets": 0,
    "wiring": 1, "graphviz": 1, "outcome": 1,
    "station": 2, "dexterity": 2, "preflight": 2,
    "controller_parts": 3, "fault_injection": 3,
    "giver_controller": 4, "receiver_controller": 4,
    "builder": 5,
    "simulate": 6, "approach": 6, "settle": 6, "plots": 6, "recording": 6,
    "replay": 7,
}
#: The settings layer: loading a scenario imports none of these (no system, no diagram).
SYSTEM_PACKAGES = ("handover_drake.systems", "pydrake.systems")

#: A function-level import must follow a comment starting with this, saying why it is lazy.
LAZY_MARK = "# lazy import:"


def package_modules(roots: dict[str, Path]) -> dict[str, Path]:
    """Module name -> file, for every ``.py`` below each package root (name -> folder)."""
    modules = {}
    for name, folder in roots.items():
        for path in sorted(folder.rglob("*.py")):
            parts = path.relative_to(folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join((name, *parts))] = path
    return modules


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def imports_of(module: str, path: Path, modules: dict[str, Path]):
    """``(target module, line, at module level)`` for each import of a package module.

    ``from X import name`` counts as an import of ``X.name`` when that is a module, else
    of ``X``; relative imports are resolved against ``module``."""
    tree = _parse(path)
    in_function = _nodes_inside_functions(tree)
    here = module if _is_package(path) else module.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = here.split(".")[: len(here.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                       for a in node.names]
        else:
            continue
        for target in targets:
            if target == PACKAGE or target.startswith(PACKAGE + "."):
                while target not in modules and "." in target:  # import a.b.attr
                    target = target.rpartition(".")[0]
                out.append((target, node.lineno, id(node) not in in_function))
    return out


@functools.cache
def _parse(path: Path):
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _nodes_inside_functions(tree) -> set[int]:
    inside = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            inside.update(id(n) for n in ast.walk(node) if n is not node)
    return inside


def layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def upward_imports(modules: dict[str, Path], ranks: dict[str, int]) -> list[str]:
    """Every import of a module of a higher rank or of a sibling layer of the same rank."""
    bad = []
    for module, path in modules.items():
        src = layer(module)
        for target, line, _ in imports_of(module, path, modules):
            dst = layer(target)
            if src == dst:
                continue
            if dst not in ranks or src not in ranks:
                bad.append(f"{module}:{line} -> {target}: layer {dst if dst not in ranks else src}"
                           " has no rank; add it to RANKS (and docs/concepts/architecture.md)")
            elif ranks[dst] >= ranks[src]:
                kind = "a sibling layer" if ranks[dst] == ranks[src] else "a higher layer"
                bad.append(f"{path.relative_to(REPO) if path.is_relative_to(REPO) else path}"
                           f":{line}: {module} (rank {ranks[src]}) imports {target} (rank "
                           f"{ranks[dst]}), {kind}")
    return bad


def scenario_module(module: str) -> str | None:
    """The name of a module of ``scenario`` inside it (``__init__`` for the package)."""
    parts = module.split(".")
    if len(parts) < 2 or parts[1] != "scenario":
        return None
    return parts[2] if len(parts) > 2 else "__init__"


def scenario_upward_imports(modules: dict[str, Path], ranks: dict[str, int]) -> list[str]:
    """Imports inside ``scenario`` of a module of a higher sub-rank (``SCENARIO_RANKS``),
    and modules of ``scenario`` without a sub-rank."""
    bad = []
    for module, path in modules.items():
        src = scenario_module(module)
        if src is None:
            continue
        if src not in ranks:
            bad.append(f"{module} has no sub-rank; add it to SCENARIO_RANKS")
            continue
        for target, line, _ in imports_of(module, path, modules):
            dst = scenario_module(target)
            if dst is None or dst == src or dst not in ranks:
                continue
            if ranks[dst] > ranks[src]:
                bad.append(f"{module}:{line} (sub-rank {ranks[src]}) imports {target} "
                           f"(sub-rank {ranks[dst]})")
    return bad


def settings_import_systems(modules: dict[str, Path], ranks: dict[str, int]) -> list[str]:
    """Imports of a system package (:data:`SYSTEM_PACKAGES`) by a module of the settings
    layer (sub-rank 0 of ``scenario``), read from every ``import`` statement."""
    bad = []
    for module, path in modules.items():
        if ranks.get(scenario_module(module)) != 0:
            continue
        for node in ast.walk(_parse(path)):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                if any(name == p or name.startswith(p + ".") for p in SYSTEM_PACKAGES):
                    bad.append(f"{module}:{node.lineno} imports {name}")
    return bad


def import_cycles(modules: dict[str, Path]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    graph = {m: sorted({t for t, _, _ in imports_of(m, p, modules) if t != m})
             for m, p in modules.items()}
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return cycles


def unexplained_lazy_imports(modules: dict[str, Path]) -> list[str]:
    """Function-level imports (of any package) without a ``# lazy import: why`` comment
    on the line above them or above the run of imports they end."""
    bad = []
    for path in modules.values():
        text = path.read_text(encoding="utf-8")
        lines = text.splitlines()
        tree = _parse(path)
        for func in ast.walk(tree):
            if not isinstance(func, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for block in _blocks(func):
                for i, node in enumerate(block):
                    if not isinstance(node, ast.Import | ast.ImportFrom):
                        continue
                    first = i
                    while first > 0 and isinstance(block[first - 1], ast.Import | ast.ImportFrom):
                        first -= 1
                    above = lines[block[first].lineno - 2].strip()
                    if not above.startswith(LAZY_MARK):
                        where = path.relative_to(REPO) if path.is_relative_to(REPO) else path
                        bad.append(f"{where}:{node.lineno}: {lines[node.lineno - 1].strip()}")
    return bad


def _blocks(func):
    """Statement lists directly inside ``func`` (its body and nested compound statements,
    not nested functions, which are visited on their own)."""
    todo = [func]
    while todo:
        node = todo.pop()
        for name in ("body", "orelse", "finalbody", "handlers", "cases"):
            block = getattr(node, name, None)
            if isinstance(block, list) and block and isinstance(block[0], ast.AST):
                if all(isinstance(s, ast.stmt) for s in block):
                    yield block
                todo.extend(s for s in block
                            if not isinstance(s, ast.FunctionDef | ast.AsyncFunctionDef))


def _repository_modules():
    return package_modules({PACKAGE: REPO / PACKAGE, f"{PACKAGE}.models": REPO / "models"})


def test_every_module_is_read():
    modules = _repository_modules()
    assert f"{PACKAGE}.apps.experiments" in modules and f"{PACKAGE}.ds.gmr" in modules
    assert f"{PACKAGE}.models" in modules  # the package data folder, mapped in pyproject
    assert len(modules) > 80
    assert {layer(m) for m in modules} <= set(RANKS), "a layer without a rank"


def test_imports_point_down_only():
    bad = upward_imports(_repository_modules(), RANKS)
    assert not bad, "upward or sideways imports:\n" + "\n".join(bad)


def test_scenario_modules_import_down_their_sub_ranks_only():
    bad = scenario_upward_imports(_repository_modules(), SCENARIO_RANKS)
    assert not bad, "upward imports inside scenario:\n" + "\n".join(bad)


def test_the_settings_import_no_system():
    bad = settings_import_systems(_repository_modules(), SCENARIO_RANKS)
    assert not bad, "the scenario's settings import systems:\n" + "\n".join(bad)


def test_loading_a_scenario_builds_nothing():
    """In a fresh interpreter, loading and checking every preset imports no module of the
    package's systems, station, controllers or builder."""
    code = (
        "import sys\n"
        "from handover_drake.scenario.config import load_scenario, preset_names\n"
        "for name in preset_names():\n"
        "    load_scenario(name)\n"
        "heavy = ('handover_drake.systems',) + tuple('handover_drake.scenario.' + m for m in\n"
        "    ('station', 'builder', 'giver_controller', 'receiver_controller', 'preflight'))\n"
        "print(sorted(m for m in sys.modules if m.startswith(heavy)))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]", f"loading a scenario imported {run.stdout.strip()}"


def test_no_import_cycles():
    cycles = import_cycles(_repository_modules())
    assert not cycles, "modules importing each other: " + "; ".join(" <-> ".join(c)
                                                                     for c in cycles)


def test_imports_at_module_top_unless_explained():
    bad = unexplained_lazy_imports(_repository_modules())
    assert not bad, (f"function-level imports without a '{LAZY_MARK} why' comment above "
                     "(move them to the top of the module):\n" + "\n".join(bad))


# -- the checks catch what they are for, on a small package written here ------------------


def _write(root: Path, files: dict[str, str]) -> dict[str, Path]:
    for rel, text in files.items():
        p = root / PACKAGE / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return package_modules({PACKAGE: root / PACKAGE})


@pytest.fixture
def tiny(tmp_path):
    return lambda files: _write(tmp_path, {"__init__.py": "", "ds/__init__.py": "",
                                           "scenario/__init__.py": "", **files})


def test_checker_flags_an_upward_import_inside_a_function(tiny):
    modules = tiny({
        "ds/gmr.py": ("def f():\n    # lazy import: test\n"
                      "    from handover_drake.scenario import x\n"),
        "scenario/x.py": "from handover_drake.ds import gmr\n",
    })
    bad = upward_imports(modules, RANKS)
    assert len(bad) == 1 and "handover_drake.ds.gmr (rank 2) imports handover_drake.scenario.x" \
        in bad[0]


def test_checker_flags_a_sibling_and_an_unranked_layer(tiny):
    modules = tiny({"data/__init__.py": "from handover_drake import evaluation\n",
                    "evaluation/__init__.py": "", "extra.py": "import handover_drake.ds\n"})
    bad = upward_imports(modules, RANKS)
    assert any("a sibling layer" in b for b in bad)
    assert any("extra has no rank" in b for b in bad)


def test_checker_flags_the_old_chain_from_the_settings_to_the_diagram(tiny):
    """The chain config -> guard -> builder -> controllers -> systems that loading a
    scenario used to walk."""
    modules = tiny({
        "systems/__init__.py": "",
        "scenario/config.py": "from handover_drake.scenario.preflight import check\n",
        "scenario/preflight.py": "from handover_drake.scenario.builder import grasp_offset\n",
        "scenario/builder.py": "from handover_drake.scenario import giver_controller\n",
        "scenario/giver_controller.py": "from handover_drake.systems import x\n",
        "scenario/checks.py": "from pydrake.systems.framework import LeafSystem\n",
    })
    up = scenario_upward_imports(modules, SCENARIO_RANKS)
    assert len(up) == 2 and "scenario.config:1 (sub-rank 0)" in up[0] \
        and "scenario.preflight:1 (sub-rank 2) imports handover_drake.scenario.builder" in up[1]
    assert settings_import_systems(modules, SCENARIO_RANKS) == [
        "handover_drake.scenario.checks:1 imports pydrake.systems.framework"]


def test_checker_finds_a_cycle_through_relative_and_lazy_imports(tiny):
    modules = tiny({
        "ds/a.py": "from .b import g\n",
        "ds/b.py": "def g():\n    from handover_drake.ds.c import h\n",
        "ds/c.py": "from handover_drake.ds import a\n",
        "ds/d.py": "from handover_drake.ds import a\n",
    })
    assert import_cycles(modules) == [[f"{PACKAGE}.ds.{m}" for m in "abc"]]


def test_checker_wants_a_reason_for_a_function_level_import(tiny):
    modules = tiny({"ds/e.py": (
        "def f():\n    # lazy import: heavy\n    import json\n    import csv\n\n"
        "def g(x):\n    if x:\n        import zipfile\n    return x\n")})
    bad = unexplained_lazy_imports(modules)
    assert len(bad) == 1 and bad[0].endswith(":8: import zipfile")
