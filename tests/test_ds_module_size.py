"""The learner's modules stay small enough to hold in one's head: every module of
``handover_drake/ds`` has at most 800 lines and every function (or method) at most 120."""

from __future__ import annotations

import ast
from pathlib import Path

DS = Path(__file__).resolve().parents[1] / "handover_drake" / "ds"
MAX_MODULE_LINES = 800
MAX_FUNCTION_LINES = 120


def long_functions(path: Path, limit: int) -> list[str]:
    """``module:line name (n lines)`` of every function longer than ``limit`` lines."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            n = node.end_lineno - node.lineno + 1
            if n > limit:
                out.append(f"{path.name}:{node.lineno} {node.name} ({n} lines)")
    return out


def test_ds_modules_and_functions_are_short():
    modules = sorted(DS.glob("*.py"))
    assert len(modules) > 10  # the folder was found
    too_long = [f"{p.name} ({n} lines)" for p in modules
                if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES]
    assert not too_long, f"modules over {MAX_MODULE_LINES} lines: {too_long}"
    functions = [f for p in modules for f in long_functions(p, MAX_FUNCTION_LINES)]
    assert not functions, f"functions over {MAX_FUNCTION_LINES} lines: {functions}"


def test_the_size_check_finds_a_long_function(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    (tmp_path / "m.py").write_text(f"def short():\n    return 1\n\n\ndef long():\n{body}\n")
    assert long_functions(tmp_path / "m.py", MAX_FUNCTION_LINES) == ["m.py:5 long (121 lines)"]
