"""Simulators of one system in several contexts, advanced in turns: each context's updates
fall between the others', so state that leaked from one context into another shows."""

from __future__ import annotations

from pydrake.systems.analysis import Simulator


def advance_interleaved(system, contexts, steps: int = 10, dt: float = 0.01) -> None:
    """Advance a :class:`Simulator` of ``system`` per context to ``dt``, ``2 dt``, …,
    ``steps · dt``, one context after the other at every step."""
    sims = [Simulator(system, context) for context in contexts]
    for k in range(1, steps + 1):
        for sim in sims:
            sim.AdvanceTo(k * dt)
