"""Checks shared by the systems' frozen parameter dataclasses.

Each state machine's parameters are a frozen dataclass (e.g.
:class:`~handover_drake.systems.release.ReleaseParameters`) that checks every value in
``__post_init__`` with these helpers, so a bad value is reported once, by name (a
:class:`~handover_drake.errors.HandoverError`), when the parameters are made, and a system
holding them can rely on them.
"""

from __future__ import annotations

import math

from handover_drake.errors import HandoverError


def store(instance, name: str, value) -> None:
    """Set field ``name`` of a frozen dataclass ``instance`` (in its ``__post_init__``)."""
    object.__setattr__(instance, name, value)


def finite(what: str, name: str, value, unit: str = "") -> float:
    """``value`` as a float; a non-finite or non-numeric value raises a
    :class:`~handover_drake.errors.HandoverError` naming ``what``'s ``name``."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise HandoverError(f"{what} {name} must be a number{_in(unit)}; got {value!r}") from None
    if not math.isfinite(value):
        raise HandoverError(f"{what} {name} must be a finite number{_in(unit)}; got {value}")
    return value


def nonnegative(what: str, name: str, value, unit: str = "") -> float:
    """``value`` as a float, which must be finite and ≥ 0."""
    value = finite(what, name, value, unit)
    if value < 0.0:
        raise HandoverError(f"{what} {name} must be ≥ 0{_in(unit)}; got {value}")
    return value


def positive(what: str, name: str, value, unit: str = "") -> float:
    """``value`` as a float, which must be finite and > 0."""
    value = finite(what, name, value, unit)
    if value <= 0.0:
        raise HandoverError(f"{what} {name} must be > 0{_in(unit)}; got {value}")
    return value


def checked(parameters, kind: type, who: str):
    """``parameters`` if it is a ``kind``; else a clear error saying what ``who`` needs."""
    if not isinstance(parameters, kind):
        raise HandoverError(
            f"{who} takes its parameters as a {kind.__name__}; got {type(parameters).__name__} "
            f"(make one with {kind.__name__}(...), or dataclasses.replace on the scenario's)")
    return parameters


def _in(unit: str) -> str:
    return f" ({unit})" if unit else ""
