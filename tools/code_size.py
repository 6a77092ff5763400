"""Modules and functions over the size limits (``.venv/bin/python tools/code_size.py``).

A module's size is its number of lines (as ``wc -l`` counts them); a function's is the
lines from its ``def`` to its last statement (its docstring, comments and nested
functions included, decorators not), read with ``ast``. Methods and nested functions
are measured on their own too. ``tests/test_code_size.py`` holds the package to the
limits; this prints what exceeds them and exits 1 if anything does.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

MAX_MODULE_LINES = 800
MAX_FUNCTION_LINES = 120


def python_files(root: Path) -> list[Path]:
    return sorted(root.rglob("*.py"))


def module_lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


def function_lines(path: Path) -> dict[str, int]:
    """``qualified name -> lines`` of every function and method of a module."""
    sizes: dict[str, int] = {}

    def visit(node, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                name = f"{prefix}{child.name}"
                if not isinstance(child, ast.ClassDef):
                    sizes[name] = child.end_lineno - child.lineno + 1
                visit(child, f"{name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)), "")
    return sizes


def oversized(root: Path, max_module: int = MAX_MODULE_LINES,
              max_function: int = MAX_FUNCTION_LINES) -> tuple[dict, dict]:
    """``({module: lines}, {"module:function": lines})`` of everything over the limits,
    module paths relative to ``root``'s parent (``handover_drake/ds/learning.py``)."""
    modules, functions = {}, {}
    for path in python_files(root):
        name = path.relative_to(root.parent).as_posix()
        if (lines := module_lines(path)) > max_module:
            modules[name] = lines
        for function, lines in function_lines(path).items():
            if lines > max_function:
                functions[f"{name}:{function}"] = lines
    return modules, functions


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", nargs="?", default=str(REPO / "handover_drake"),
                        help="package folder to measure (default: handover_drake/)")
    parser.add_argument("--max-module", type=int, default=MAX_MODULE_LINES)
    parser.add_argument("--max-function", type=int, default=MAX_FUNCTION_LINES)
    args = parser.parse_args(argv)
    root = Path(args.root).resolve()
    if not root.is_dir():
        print(f"{args.root} is not a folder; give a package folder", file=sys.stderr)
        return 2
    modules, functions = oversized(root, args.max_module, args.max_function)
    for name, lines in sorted(modules.items(), key=lambda item: -item[1]):
        print(f"module   {lines:5d} lines  {name}")
    for name, lines in sorted(functions.items(), key=lambda item: -item[1]):
        print(f"function {lines:5d} lines  {name}")
    if not modules and not functions:
        print(f"no module over {args.max_module} lines, no function over "
              f"{args.max_function} lines in {root.name}/")
    return 1 if modules or functions else 0


if __name__ == "__main__":
    sys.exit(main())
