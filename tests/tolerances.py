"""How tests compare numbers: bit for bit only where bits are copied, otherwise within a
stated tolerance.

``assert_same_bits`` is for values that were copied, not computed: a file read back, a
seeded generator run twice, a sign flip, integer labels, boolean masks, a zero set by
construction. Every call names why the bits must be the same. ``assert_within_ulp`` is for
the same quantity computed twice in different ways (a batch path and a one-sample path, a
value stored in a summary and recomputed from the loaded file): a rearrangement of float
operations moves a result by a few units in the last place (ULP), a BLAS kernel of
another machine likewise, so the bound is a stated number of ULP of the values' magnitude.
``tests/test_exact_comparisons.py`` keeps bare bitwise comparisons out of the tests.
"""

from __future__ import annotations

import numpy as np

#: ULP allowed by default for a rearrangement of a few float operations.
DEFAULT_ULPS = 8


def assert_same_bits(actual, expected, *, why: str) -> None:
    """``actual`` and ``expected`` are equal to the bit (NaN where NaN); ``why`` says why
    they must be (what copied the bits)."""
    if not why.strip():
        raise ValueError("assert_same_bits needs a reason: what copied the bits?")
    np.testing.assert_array_equal(actual, expected, err_msg=f"expected the same bits: {why}")


def assert_within_ulp(actual, expected, ulps: float = DEFAULT_ULPS, *, scale=None) -> None:
    """``|actual - expected| ≤ ulps · eps · s`` elementwise, with ``s`` the larger magnitude
    of the two values (or ``scale``, e.g. the array's norm for entries that cancel to zero)."""
    a = np.asarray(actual, dtype=float)
    b = np.asarray(expected, dtype=float)
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg="NaN in different places")
    s = np.maximum(np.abs(a), np.abs(b)) if scale is None else np.asarray(scale, float)
    bound = ulps * np.finfo(float).eps * s
    diff = np.abs(np.where(np.isnan(a), 0.0, a - b))
    worst = np.argmax(np.ravel(diff - bound))
    assert np.all(diff <= bound), (
        f"differ by more than {ulps} ULP: |Δ| = {np.ravel(diff)[worst]:.3g} at flat index "
        f"{worst}, bound {np.ravel(np.broadcast_to(bound, diff.shape))[worst]:.3g}")
