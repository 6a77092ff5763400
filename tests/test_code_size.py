"""Modules of at most 800 lines and functions of at most 120 in ``handover_drake/``,
measured by ``tools/code_size.py`` (lines of a file; a function from its ``def`` to its
last line, read with ``ast``).

None is over them. A module or function that must be over them for a while is listed
below with its size: it may not grow, and it leaves the list once within the limits.
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))

import code_size  # noqa: E402

#: Modules over ``code_size.MAX_MODULE_LINES``, with their lines (none).
KNOWN_LONG_MODULES: dict[str, int] = {}

#: Functions over ``code_size.MAX_FUNCTION_LINES``, with their lines (none).
KNOWN_LONG_FUNCTIONS: dict[str, int] = {}


def _over_the_known(measured: dict, known: dict, limit: int, kind: str) -> list[str]:
    bad = []
    for name, lines in sorted(measured.items()):
        if name not in known:
            bad.append(f"{name}: {lines} lines, over the limit of {limit}; split the {kind}")
        elif lines > known[name]:
            bad.append(f"{name}: {lines} lines, grown from {known[name]}; split the {kind}")
    return bad


def test_no_module_or_function_over_the_limits_but_the_known_ones():
    modules, functions = code_size.oversized(REPO / "handover_drake")
    bad = (_over_the_known(modules, KNOWN_LONG_MODULES, code_size.MAX_MODULE_LINES, "module")
           + _over_the_known(functions, KNOWN_LONG_FUNCTIONS, code_size.MAX_FUNCTION_LINES,
                             "function"))
    assert not bad, "\n".join(bad)


def test_the_known_ones_are_still_over_the_limits():
    """An entry that is within the limits (or gone) leaves the list, so it cannot grow back."""
    modules, functions = code_size.oversized(REPO / "handover_drake")
    stale = sorted(set(KNOWN_LONG_MODULES) - set(modules)) + sorted(
        set(KNOWN_LONG_FUNCTIONS) - set(functions))
    assert not stale, ("within the limits now (or gone); remove from tests/test_code_size.py: "
                       + ", ".join(stale))


def test_the_measure_counts_lines_and_nested_functions(tmp_path):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "small.py").write_text("x = 1\n")
    (package / "big.py").write_text(
        "import functools\n"                    # 1
        "\n"                                    # 2
        "@functools.cache\n"                    # 3 (the decorator is not counted)
        "def outer():\n"                        # 4
        '    """Doc."""\n'                      # 5
        "    def inner():\n"                    # 6
        "        return 1\n"                    # 7
        "\n"                                    # 8
        "    return inner()\n"                  # 9
        "\n"                                    # 10
        "\n"                                    # 11
        "class C:\n"                            # 12
        "    def method(self):\n"               # 13
        "        # a comment\n"                 # 14
        "        return 2\n"                    # 15
    )
    assert code_size.module_lines(package / "big.py") == 15
    assert code_size.function_lines(package / "big.py") == {
        "outer": 6, "outer.inner": 2, "C.method": 3}
    modules, functions = code_size.oversized(package, max_module=10, max_function=2)
    assert modules == {"pkg/big.py": 15}
    assert functions == {"pkg/big.py:outer": 6, "pkg/big.py:C.method": 3}
    assert code_size.main([str(package), "--max-module", "10", "--max-function", "2"]) == 1
    assert code_size.main([str(package)]) == 0
