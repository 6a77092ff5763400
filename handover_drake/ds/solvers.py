"""Drake solvers by name for the learners' programs, with one clear error when unusable."""

from __future__ import annotations

import pydrake.solvers

from handover_drake.errors import SolverError

#: Solver names (lower case) -> their ``pydrake.solvers`` classes.
SOLVER_CLASSES = {
    "clarabel": "ClarabelSolver",
    "scs": "ScsSolver",
    "csdp": "CsdpSolver",
    "mosek": "MosekSolver",
    "gurobi": "GurobiSolver",
    "snopt": "SnoptSolver",
    "ipopt": "IpoptSolver",
    "nlopt": "NloptSolver",
    "osqp": "OsqpSolver",
    "clp": "ClpSolver",
}


def make_solver(name: str | None, default: str = "Clarabel"):
    """A Drake solver by name (``"Clarabel"``, ``"SCS"``, ``"CSDP"``, ``"SNOPT"``, ...).

    Raises :class:`SolverError` for an unknown name or a solver that is not
    available or not enabled here (e.g. Mosek without a licence).
    """
    name = default if name is None else str(name)
    key = name.strip().lower()
    if key not in SOLVER_CLASSES:
        raise SolverError(
            f"unknown solver {name!r}; choose one of "
            f"{', '.join(sorted(c[:-6] for c in SOLVER_CLASSES.values()))}"
        )
    cls = getattr(pydrake.solvers, SOLVER_CLASSES[key])
    solver = cls()
    if not solver.available():
        raise SolverError(
            f"solver {name} is not compiled into this Drake build; use Clarabel or SCS "
            "(sdp) or SNOPT or IPOPT (seds)"
        )
    if not solver.enabled():
        raise SolverError(
            f"solver {name} is compiled in but not enabled here (it needs a licence, e.g. "
            "MOSEKLM_LICENSE_FILE for Mosek); use Clarabel or SCS (sdp) or SNOPT or IPOPT (seds)"
        )
    return solver


def check_solver_accepts(solver, prog, method: str, suggestion: str) -> None:
    """Raise :class:`SolverError` (suggesting ``suggestion``) if ``solver`` cannot take
    ``prog`` (e.g. a quadratic cost for a linear-cost-only solver)."""
    if not solver.AreProgramAttributesSatisfied(prog):
        why = solver.ExplainUnsatisfiedProgramAttributes(prog).strip().replace("\n", " ")
        raise SolverError(
            f"solver {solver.solver_id().name()} cannot solve the {method} program ({why}); "
            f"use {suggestion}"
        )
