"""Package data: the shipped default model and small excerpts of real recordings.

Nothing here needs the network. The full recordings live in the repository's ``data/``
folder (beside the package in a checkout), found with :func:`repository_data_path`.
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


def repository_data_path(*parts: str) -> Path:
    """Path below the repository's ``data/`` folder of real recordings (``data/README.md``).

    It is beside the ``handover_drake`` package in a checkout (and in an editable
    install); an installed wheel does not carry it, so callers check that it exists.
    """
    return Path(__file__).resolve().parents[2].joinpath("data", *parts)
