"""Named state for the state machines: a float vector whose entries are known by name.

Drake keeps a LeafSystem's discrete state as one float vector. A :class:`StateLayout`
describes such a vector once, as a sequence of :class:`Field`: a name, a size (a vector
field takes that many consecutive entries), its initial value and, for a phase, the
:class:`~enum.IntEnum` it holds. A :class:`StateView` reads and writes a vector (a copy of
a context's discrete state) by those names, so the state machines never index by hand and
a port that exports the raw vector for the logs keeps a layout that the field list
documents (:meth:`StateLayout.describe`).

Two conventions, both handled here and nowhere else:

* **Phases** are stored as the integer value of their enum member. Reading a phase field
  returns the member, writing one accepts only a member of that enum (or its integer): the
  float becomes an enum in this one place.
* **"Not yet"**: a field that records *when* something happened (or since when) holds
  :data:`NOT_YET` (NaN) until it does. The machines ask :meth:`StateView.is_set`, reset
  with :meth:`StateView.clear` and record first occurrences with
  :meth:`StateView.set_once`; they never test for NaN themselves. NaN is kept (rather than
  a flag beside each time) because the exported vectors and the ``event_times`` ports
  already mean "has not happened" by it.

A state machine owns its state: the Drake system around it makes one machine per context
it reads (e.g. :meth:`~handover_drake.systems.release.ReleaseLogic.machine_at`), so two
contexts never share one. Pure numpy: the machines that use it stay testable without Drake.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from handover_drake.errors import HandoverError

#: The value of a time (or "since") field whose moment has not come yet.
NOT_YET = math.nan

#: Slack on the state machines' time comparisons (s): a condition held for its duration up
#: to the rounding of the sample times counts as held.
TIME_SLACK = 1e-9


@dataclass(frozen=True)
class Field:
    """One named entry (or ``size`` consecutive entries) of a state vector."""

    name: str
    #: Number of consecutive entries (a vector field when more than 1).
    size: int = 1
    #: Initial value of every entry (:data:`NOT_YET` unless given).
    initial: float = NOT_YET
    #: For a phase field: the enum whose integer values it holds.
    phase: type[IntEnum] | None = None

    def __post_init__(self):
        if not self.name.isidentifier():
            raise HandoverError(f"state field name {self.name!r} must be an identifier")
        if isinstance(self.size, bool) or int(self.size) != self.size or self.size < 1:
            raise HandoverError(f"state field {self.name!r}: size must be ≥ 1; got {self.size}")
        if self.phase is not None and (self.size != 1 or not issubclass(self.phase, IntEnum)):
            raise HandoverError(f"state field {self.name!r}: a phase is one IntEnum entry")


def phase_field(name: str, enum: type[IntEnum], initial: IntEnum) -> Field:
    """A phase field holding members of ``enum``, starting at ``initial``."""
    return Field(name, 1, float(int(enum(initial))), enum)


@dataclass(frozen=True)
class StateLayout:
    """The fields of a state vector, in order; each field's entries follow the previous's.

    ``what`` names the state in error messages (e.g. ``"release state"``).
    """

    what: str
    fields: tuple[Field, ...]
    _where: dict = field(init=False, repr=False, compare=False)

    def __init__(self, what: str, fields: Sequence[Field | str]):
        fields = tuple(f if isinstance(f, Field) else Field(f) for f in fields)
        where, start = {}, 0
        for f in fields:
            if f.name in where:
                raise HandoverError(f"{what}: field {f.name!r} is declared twice")
            # a phase field keeps its members by value: reading one is a dict look-up
            members = None if f.phase is None else {int(m): m for m in f.phase}
            where[f.name] = (start, f.size, members)
            start += f.size
        object.__setattr__(self, "what", str(what))
        object.__setattr__(self, "fields", fields)
        object.__setattr__(self, "_where", where)

    @property
    def size(self) -> int:
        """Number of entries of the vector."""
        return sum(f.size for f in self.fields)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    def index(self, name: str) -> int:
        """Index of the entry of the scalar field ``name`` (the first entry of a vector)."""
        return self._locate(name)[0]

    def slice(self, name: str) -> slice:
        """The entries of field ``name``."""
        start, size, _ = self._locate(name)
        return slice(start, start + size)

    def initial(self) -> np.ndarray:
        """A new vector holding every field's initial value."""
        return np.concatenate([np.full(f.size, f.initial, dtype=float) for f in self.fields])

    def view(self, vector) -> StateView:
        """A view reading and writing ``vector`` (a float array of :attr:`size` entries) in
        place."""
        vector = np.asarray(vector)
        if vector.shape != (self.size,) or vector.dtype != float:
            raise HandoverError(
                f"a {self.what} is a float vector of {self.size} entries; got "
                f"{vector.dtype} of shape {vector.shape}")
        return StateView(self, vector)

    def copy(self, vector) -> StateView:
        """A view of a copy of ``vector`` (e.g. a context's discrete state)."""
        return self.view(np.array(vector, dtype=float))

    def describe(self) -> str:
        """The layout as ``index name`` items, for docstrings and messages."""
        return ", ".join(
            f"{start}{'' if size == 1 else f'-{start + size - 1}'} {name}"
            for name, (start, size, _) in self._where.items())

    def _locate(self, name: str):
        try:
            return self._where[name]
        except KeyError:
            raise HandoverError(
                f"the {self.what} has no field {name!r}; its fields: {', '.join(self.names)}"
            ) from None


class StateView:
    """A state vector read and written by field name (see :class:`StateLayout`).

    ``view[name]`` is a float for a scalar field, the enum member for a phase field and a
    copy (an array) for a vector field; ``view[name] = value`` writes it.
    """

    __slots__ = ("layout", "vector")

    def __init__(self, layout: StateLayout, vector: np.ndarray):
        self.layout = layout
        #: The vector itself (written in place).
        self.vector = vector

    def __getitem__(self, name: str):
        start, size, members = self.layout._locate(name)
        if size > 1:
            return self.vector[start:start + size].copy()
        value = float(self.vector[start])
        if members is None:
            return value
        try:
            return members[int(value)]
        except (KeyError, ValueError):
            raise HandoverError(
                f"{self.layout.what} field {name!r} holds no phase: {value}") from None

    def __setitem__(self, name: str, value) -> None:
        start, size, members = self.layout._locate(name)
        if members is not None:
            if isinstance(value, bool) or value not in members:
                raise HandoverError(
                    f"{self.layout.what} field {name!r} holds one of "
                    f"{sorted(members)} (a {type(next(iter(members.values()))).__name__}); "
                    f"got {value!r}")
            value = int(value)
        if size == 1:
            self.vector[start] = value
        else:
            self.vector[start:start + size] = value

    def is_set(self, name: str) -> bool:
        """Whether the field holds a value, i.e. is not :data:`NOT_YET` (every entry of a
        vector field)."""
        start, size, _ = self.layout._locate(name)
        return not bool(np.isnan(self.vector[start:start + size]).any())

    def clear(self, *names: str) -> None:
        """Set each of ``names`` back to :data:`NOT_YET`."""
        for name in names:
            self.vector[self.layout.slice(name)] = NOT_YET

    def set_once(self, name: str, value: float) -> None:
        """Record ``value`` unless the field already holds one (a first occurrence)."""
        if not self.is_set(name):
            self[name] = value

    def copy(self) -> np.ndarray:
        """A copy of the vector."""
        return self.vector.copy()
