"""Package data: the shipped default model and small excerpts of real recordings.

Nothing here needs the network or the development data folder.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def resource_path(name: str) -> Path:
    """Path of a file shipped in ``handover_drake/resources``."""
    return Path(str(files(__package__).joinpath(name)))


def default_model_path() -> Path:
    """Path of the shipped default pose DS (``handover-drake train --preset default``)."""
    return resource_path("default_model.npz")
