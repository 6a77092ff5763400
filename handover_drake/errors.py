"""The package's one exception type for errors a user can cause.

Every error a user can provoke (a bad file, NaN, a non-unit quaternion, too few
samples, a solver failure, an unknown option, an output that cannot be written)
raises :class:`HandoverError` (or a subclass) with a message that says what is
wrong and what to do.  The CLI prints it in one line and exits non-zero.
"""


class HandoverError(ValueError):
    """An error caused by the user's input or settings; the message says what to do."""


class DataError(HandoverError):
    """A demonstration or data file is missing, malformed or physically invalid."""


class ModelError(HandoverError):
    """A model file is missing, corrupt, of a future format or of the wrong dimension."""


class SolverError(HandoverError):
    """An optimisation failed, was infeasible or returned an uncertified result."""


class ScenarioError(HandoverError):
    """A scenario is unknown, malformed or physically impossible."""


class OutputError(HandoverError):
    """An output file or folder cannot be written (permission, read-only, disk full, a file
    in the way)."""
