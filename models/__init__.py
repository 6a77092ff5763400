"""URDF/SDF models of handover_drake: found as ``package://handover_drake_models/...``."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

PACKAGE_NAME = "handover_drake_models"


def models_dir() -> Path:
    """Folder holding ``package.xml`` and the model files."""
    return Path(str(files(__package__)))


def add_package(parser) -> None:
    """Register ``package://handover_drake_models`` with a Drake ``Parser`` (no network)."""
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(models_dir() / "package.xml"))


def package_url(name: str) -> str:
    """``package://`` URL of a shipped model file, e.g. ``package_url("lwr4.urdf")``."""
    return f"package://{PACKAGE_NAME}/{name}"
