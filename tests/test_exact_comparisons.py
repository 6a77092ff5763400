"""No test compares floats bit for bit by accident.

A bitwise comparison is right only where bits are copied; after arithmetic another BLAS
kernel or summation order changes the last bits. Tests compare exactly only through
``tolerances.assert_same_bits``, which names why the bits must be the same; this test
fails on any bare ``assert_array_equal``, ``array_equal`` or ``assert_equal`` in the tests.
"""

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent
BITWISE = {"assert_array_equal", "array_equal", "assert_equal", "array_equiv"}
#: The one place allowed to call them: the helper that states the reason.
ALLOWED = {TESTS / "tolerances.py"}


def bitwise_calls(source: str) -> list[int]:
    """Line numbers of calls to a bitwise array comparison in ``source``."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if name in BITWISE:
                lines.append(node.lineno)
    return lines


def test_no_bare_bitwise_comparison_in_the_tests():
    found = []
    for path in sorted(TESTS.rglob("*.py")):
        if path in ALLOWED:
            continue
        found += [f"{path.relative_to(TESTS)}:{n}" for n in bitwise_calls(path.read_text())]
    assert not found, (
        "bitwise comparisons without a stated reason (use tolerances.assert_same_bits(..., "
        f"why=...) where bits are copied, a tolerance otherwise): {found}")


def test_the_scan_sees_each_spelling():
    src = ("import numpy as np\nnp.testing.assert_array_equal(a, b)\nassert np.array_equal(a, b)\n"
           "from numpy.testing import assert_equal\nassert_equal(a, b)\n")
    assert bitwise_calls(src) == [2, 3, 5]
