"""A self-contained HTML replay of a handover (Meshcat's recording, ``StaticHtml``).

Meshcat runs locally (no network); the recording of the simulated run is published into
its animation and saved as one HTML file that plays in any browser, offline.
"""

from __future__ import annotations

from pathlib import Path

from handover_drake.errors import HandoverError
from handover_drake.fileio import write_text


def start_meshcat():
    """A local Meshcat server for recording (raises HandoverError if it cannot start)."""
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams()
    params.port = 0  # any free port
    try:
        return Meshcat(params)
    except RuntimeError as exc:
        raise HandoverError(f"could not start Meshcat for the HTML replay: {exc}") from None


def simulate_with_replay(scenario, html_path, model=None, duration=None):
    """Simulate ``scenario`` while recording it, write the replay to ``html_path``.

    Returns ``(result, html_path)``.
    """
    from handover_drake.scenario.simulate import simulate

    meshcat = start_meshcat()
    result = simulate(scenario, model=model, meshcat=meshcat, duration=duration)
    return result, write_replay(meshcat, html_path)


def write_replay(meshcat, html_path) -> Path:
    """Write ``meshcat``'s current scene and published recording as one HTML file."""
    html = meshcat.StaticHtml()
    path = Path(html_path)
    write_text(path, html)
    return path
