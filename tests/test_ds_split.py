"""The learner split by job fits the same models as the one-module learner it replaced.

The reference (``tests/data/learner_reference.json``) was recorded once by
``tests/learner_reference.py --record`` on the learner before it was split (commit
14e4ac2, ``handover_drake/ds/learning.py`` as one module), with the BLAS kernel named in
the file; each case gives K, ε, the metric and the gating, so no hyperparameter
selection enters. Fits on the shipped data sets: the STL KTH handovers (3-D, learned and
identity metrics, state and joint gating), two RoboTasks tasks (6-D; sdp with a learned
metric, and full SEDS), the KTH sample (direction gating) and the unconstrained GMR.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from learner_reference import (
    CASES,
    MIXTURE_PARAMETERS,
    REFERENCE,
    SOLVED_PARAMETERS,
    blas_kernels,
    fit_case,
)

#: Relative tolerance against the largest entry of each array (so that entries that are
#: zero in theory, such as the stable models' ``offsets``, are compared at the array's
#: scale). The split moves code, not arithmetic: with the recording's BLAS kernel the fits
#: are bit-identical, and EM and the metric program agree to rounding on any kernel.
RTOL = 1e-9

#: On another BLAS kernel the sums' rounding differs in the last bits, which moves an
#: interior-point solution within the solver's own accuracy (its stopping tolerances
#: are 1e-8 on the duality gap; the gains move by a few 1e-6 of their scale): the gains
#: and everything computed from them are compared at that accuracy there.
SOLVER_RTOL = 1e-5


@pytest.fixture(scope="module")
def reference():
    return json.loads(REFERENCE.read_text())


def relative_error(got, expected) -> float:
    expected = np.asarray(expected)
    scale = max(float(np.abs(expected).max()), 1e-300)
    return float(np.abs(np.asarray(got) - expected).max()) / scale


@pytest.mark.parametrize("name", list(CASES))
def test_split_learner_fits_the_reference(name, reference):
    model, probes = fit_case(name)
    ref = reference[name]
    # the same data (the 6-D pairs' frame rotations are matrix products: rounding only)
    assert relative_error(probes, ref["probes"]) <= RTOL
    learner = CASES[name][1]
    if learner == "seds" and blas_kernels() != reference["blas"]:
        # SEDS solves for every parameter with a nonlinear solver, whose path from a start
        # that moved within the SDP's accuracy ends elsewhere: its start and its guarantee
        # (never worse than the start) are what another kernel can be held to.
        start = model.info["seds"]["start_objective"]
        assert relative_error(start, ref["start_objective"]) <= SOLVER_RTOL
        assert model.info["objective"] <= start
        return
    same_kernel = blas_kernels() == reference["blas"]
    # gmr's gains are closed-form (no solver), and so are the EM parameters of sdp
    solved_tol = RTOL if same_kernel or learner == "gmr" else SOLVER_RTOL
    arrays = {p: (getattr(model, p), RTOL) for p in MIXTURE_PARAMETERS}
    arrays.update({p: (getattr(model, p), solved_tol) for p in SOLVED_PARAMETERS})
    arrays["predictions"] = (model.predict(probes), solved_tol)
    for parameter, (got, tol) in arrays.items():
        err = relative_error(got, ref[parameter])
        assert err <= tol, f"{name}: {parameter} differs by {err:.3g} of its largest entry"
