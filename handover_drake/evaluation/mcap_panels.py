"""The panels of the Foxglove layout (``docs/foxglove/handover_layout.json``) drawn offline
from a run's MCAP log: the hands' and the object's paths in 3-D, the speeds, the wrist loads
and forces, and the events. Everything is read from the MCAP file (with
:mod:`handover_drake.logs.mcap_reader`), nothing from ``log.npz``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from handover_drake.errors import DataError
from handover_drake.evaluation import style
from handover_drake.logs import read_messages, read_pose_topic, topics

#: The 3-D panel's pose topics: (topic, label, colour, line style).
PATH_TOPICS = (
    ("/giver/hand_pose", "giver's hand", style.GIVER_COLOUR, "-"),
    ("/receiver/hand_pose", "receiver's hand", style.RECEIVER_COLOUR, "-"),
    ("/object/pose", "object", style.OBJECT_COLOUR, "-"),
    ("/giver/perceived_receiver_hand", "receiver's hand as the giver sees it",
     style.HUMAN_COLOUR, style.HUMAN_LINESTYLE),
)
#: The speed panel: (topic, field, label, colour, line style).
SPEED_TOPICS = (
    ("/giver/hand_twist", "speed", "giver's hand", style.GIVER_COLOUR, "-"),
    ("/receiver/hand_twist", "speed", "receiver's hand", style.RECEIVER_COLOUR, "-"),
    ("/giver/ds_twist", "speed", "giver's DS command", style.GIVER_COLOUR, (0, (3, 1.5))),
)
#: The wrench panel: (topic, field, label, colour, line style).
WRENCH_TOPICS = (
    ("/giver/wrist_wrench", "load_along_gravity", "giver's load along gravity",
     style.GIVER_COLOUR, "-"),
    ("/receiver/wrist_wrench", "load_along_gravity", "receiver's load along gravity",
     style.RECEIVER_COLOUR, "-"),
    ("/giver/wrist_wrench", "force.z", "giver's wrist force z", style.GIVER_COLOUR,
     (0, (1, 1))),
    ("/receiver/wrist_wrench", "force.z", "receiver's wrist force z", style.RECEIVER_COLOUR,
     (0, (1, 1))),
)


def _series(path, topic: str, field: str):
    """``(t s, values)`` of a JSON topic's field (``a.b`` for nested ones; None -> NaN)."""
    t, values = [], []
    for log_ns, _, msg in read_messages(path, topic):
        v = msg
        for key in field.split("."):
            v = v.get(key) if isinstance(v, dict) else None
        t.append(log_ns * 1e-9)
        values.append(math.nan if v is None else float(v))
    return np.array(t), np.array(values)


def run_events(path) -> list[tuple[float, str, str]]:
    """``(t s, name, message)`` of every message of ``/events``."""
    return [(ns * 1e-9, m.name, m.message) for ns, _, m in read_messages(path, "/events")]


def render_run_panels(mcap_path, out_png, dpi: int = 110) -> Path:
    """Draw the layout's panels from the MCAP file ``mcap_path`` into ``out_png`` (PNG,
    atomically); returns its path. Topics the file lacks are left out of their panel; a
    file with none of the hand pose topics raises :class:`DataError`."""
    path = Path(mcap_path)
    have = topics(path)
    if not any(t in have for t, *_ in PATH_TOPICS):
        raise DataError(f"{path} holds none of the pose topics of a run "
                        f"({', '.join(t for t, *_ in PATH_TOPICS)}); is it a run.mcap?")
    fig = style.new_figure(12.0, 7.5)
    ax3 = style.axes_3d(fig, (2, 2, 1), title="3-D: hands and object (world)")
    points = []
    for topic, label, colour, ls in PATH_TOPICS:
        if topic in have:
            track = read_pose_topic(path, topic)
            ax3.plot(*track.p.T, color=colour, ls=ls, lw=1.4, label=label)
            points.append(track.p)
    style.set_equal_3d(ax3, np.vstack(points))
    style.legend_outside(ax3, where="right")
    events = run_events(path) if "/events" in have else []
    marks = {name: t for t, name, _ in events}
    for pos, title, unit, rows in ((3, "speeds", "m/s", SPEED_TOPICS),
                                   (4, "wrist loads and forces", "N", WRENCH_TOPICS)):
        ax = fig.add_subplot(2, 2, pos)
        for topic, field, label, colour, ls in rows:
            if topic in have:
                t, v = _series(path, topic, field)
                ax.plot(t, v, color=colour, ls=ls, lw=1.2, label=label)
        style.mark_events(ax, marks)
        ax.set_title(title)
        ax.set_xlabel("time [s] (the run's clock)")
        ax.set_ylabel(unit)
        style.style_axes(ax)
        style.legend_outside(ax, where="right")
    ax = fig.add_subplot(2, 2, 2)
    ax.axis("off")
    ax.set_title("events (/events)", fontsize=style.FONT_SIZE + 1)
    lines = [f"{t:7.3f} s  {message}" for t, _, message in events] or ["(no events)"]
    ax.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", family="monospace",
            fontsize=style.FONT_SIZE - 1, transform=ax.transAxes, wrap=True)
    fig.subplots_adjust(wspace=0.9, hspace=0.45, left=0.04, right=0.86)
    (written,) = style.save_figure(fig, out_png, dpi=dpi, formats=("png",))
    return written
