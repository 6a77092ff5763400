"""A self-contained HTML replay of a handover (Meshcat's recording, ``StaticHtml``).

Meshcat runs locally (no network); the recording of the simulated run is published into
its animation and saved as one HTML file that plays in any browser, offline. The arms
stand on their pedestals at the table (:func:`~handover_drake.scenario.station.
add_pedestals_and_table`); the camera looks at the exchange site from the giver's front
left, from above the hands (:func:`frame_exchange`), so both arms, the table and the
object fill the view.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams

from handover_drake.errors import HandoverError
from handover_drake.fileio import write_text
from handover_drake.scenario.simulate import simulate


def start_meshcat():
    """A local Meshcat server for recording (raises HandoverError if it cannot start)."""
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
    meshcat = start_meshcat()
    result = simulate(scenario, model=model, meshcat=meshcat, duration=duration)
    frame_exchange(meshcat, exchange_point(result))
    return result, write_replay(meshcat, html_path)


#: Camera position relative to the point it looks at (world frame, m): in front of the
#: scene (−y), a little toward the giver (−x) and above the hands.
CAMERA_OFFSET = (-0.30, -1.30, 0.60)
#: The camera looks this far (m) below the exchange, so that the pedestals' feet stay in
#: the view with the hands near its centre.
LOOK_BELOW = 0.12


def exchange_point(result) -> np.ndarray:
    """Where the handover happens (world, m): the giver's hand at the joint grasp, else the
    exchange site the scenario names."""
    if getattr(result, "exchange_pose", None) is not None:
        return np.asarray(result.exchange_pose[:3], float)
    return np.asarray(result.scenario.exchange_site.xyz, float)


def frame_exchange(meshcat, target, offset=CAMERA_OFFSET) -> None:
    """Point Meshcat's camera just below ``target`` (world, m), from ``offset`` away; the
    pose is kept in the scene that :meth:`Meshcat.StaticHtml` saves."""
    look_at = np.asarray(target, float) - [0.0, 0.0, LOOK_BELOW]
    meshcat.SetCameraPose(look_at + np.asarray(offset, float), look_at)


def write_replay(meshcat, html_path) -> Path:
    """Write ``meshcat``'s current scene and published recording as one HTML file."""
    html = meshcat.StaticHtml()
    path = Path(html_path)
    write_text(path, html)
    return path
