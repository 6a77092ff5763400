"""The paper's figure kinds for one simulated handover, as PNG files.

- :func:`plot_paths`: 3-D paths of both hands with orientation frames along them and the
  exchange site (figures 7, 12, 15, 18);
- :func:`plot_velocities`: Euclidean norms of the linear and angular velocities of both
  hands (figures 9, 13, 16, 19);
- :func:`plot_wrist_forces`: the load each wrist senses along gravity, gripper weight
  subtracted, with the event times marked (figures 10, 14, 17, 20).

Giver in blue, receiver in green, as in the paper. Every file is written atomically.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from handover_drake import geometry as geo
from handover_drake.fileio import atomic_path

GIVER_COLOUR = "tab:blue"
RECEIVER_COLOUR = "tab:green"
EVENT_STYLES = {
    "receiver_close": ("receiver closes", "tab:gray"),
    "joint_grasp": ("joint grasp", "tab:orange"),
    "zero_crossing": ("load zero crossing", "tab:purple"),
    "release": ("giver releases", "tab:red"),
    "retract": ("retreat", "tab:brown"),
}


def _figure(figsize=(7.0, 5.0), projection=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=figsize)
    ax = fig.add_subplot(111, projection=projection) if projection else None
    return plt, fig, ax


def _save(plt, fig, path) -> Path:
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _approach_end(result) -> int:
    """Index of the last sample of the approaching phase (the joint grasp, or the end)."""
    t = result.logs["t"]
    tj = result.events.get("joint_grasp", math.nan)
    if not math.isfinite(tj):
        return len(t)
    return int(np.searchsorted(t, tj)) + 1


def plot_paths(result, path, n_frames: int = 8, frame_length: float = 0.04) -> Path:
    """3-D paths of both hands during the approach, with orientation frames (x red, y green,
    z blue) at ``n_frames`` instants and the exchange site as a yellow circle."""
    plt, fig, ax = _figure(projection="3d")
    k = max(_approach_end(result), 2)
    for key, colour, label in (
        ("giver_pose", GIVER_COLOUR, "giver (robot)"),
        ("receiver_pose", RECEIVER_COLOUR, "receiver"),
    ):
        pose = result.logs[key][:k]
        ax.plot(pose[:, 0], pose[:, 1], pose[:, 2], color=colour, label=label, lw=2.5,
                zorder=3)
        ax.scatter([pose[0, 0]], [pose[0, 1]], [pose[0, 2]], s=40, color=colour, marker="o",
                   depthshade=False)  # where the hand starts
        idx = np.linspace(0, len(pose) - 1, n_frames).astype(int)
        R = geo.quaternion_to_rotation_matrix(pose[idx, 3:])
        for axis, c in enumerate(("r", "g", "b")):
            d = R[:, :, axis] * frame_length
            ax.quiver(pose[idx, 0], pose[idx, 1], pose[idx, 2], d[:, 0], d[:, 1], d[:, 2],
                      color=c, linewidth=1)
    if result.exchange_pose is not None:
        p = result.exchange_pose[:3]
        ax.scatter([p[0]], [p[1]], [p[2]], s=160, facecolors="none", edgecolors="gold",
                   linewidths=2.5, label="exchange site")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    _equal_axes(ax, np.vstack([result.logs["giver_pose"][:k, :3],
                               result.logs["receiver_pose"][:k, :3]]))
    ax.set_title(f"{result.scenario.name}: 3-D oriented paths (approach)")
    ax.legend(loc="upper left")
    return _save(plt, fig, path)


def _equal_axes(ax, points):
    lo, hi = points.min(axis=0), points.max(axis=0)
    c, r = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 0.05)
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)


def plot_velocities(result, path) -> Path:
    """Norms of the hands' linear (m/s) and angular (rad/s) velocities over time."""
    plt, fig, _ = _figure(figsize=(7.0, 5.0))
    axes = fig.subplots(2, 1, sharex=True)
    t = result.logs["t"]
    for key, colour, label in (
        ("giver_twist", GIVER_COLOUR, "giver"),
        ("receiver_twist", RECEIVER_COLOUR, "receiver"),
    ):
        V = result.logs[key]
        axes[0].plot(t, np.linalg.norm(V[:, :3], axis=1), color=colour, label=label)
        axes[1].plot(t, np.linalg.norm(V[:, 3:], axis=1), color=colour, label=label)
    axes[0].set_ylabel("‖v‖ [m/s]")
    axes[1].set_ylabel("‖ω‖ [rad/s]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        _mark_events(ax, result.events, legend=False)
        ax.grid(alpha=0.3)
    axes[0].legend()
    axes[0].set_title(f"{result.scenario.name}: hand velocity norms")
    return _save(plt, fig, path)


def _mark_events(ax, events, legend=True):
    for name, (label, colour) in EVENT_STYLES.items():
        t = events.get(name, math.nan)
        if math.isfinite(t):
            ax.axvline(t, color=colour, ls="--", lw=1, label=label if legend else None)


def plot_wrist_forces(result, path, margin: float = 1.0) -> Path:
    """Load along gravity at both wrists (N, gripper weight subtracted) around the transfer,
    with the event times as dashed lines."""
    plt, fig, ax = _figure(figsize=(7.0, 4.0))
    ax = fig.add_subplot(111)
    t = result.logs["t"]
    ev = [v for v in result.events.values() if math.isfinite(v)]
    lo = max(0.05, min(ev) - margin) if ev else 0.05
    hi = min(t[-1], max(ev) + margin) if ev else t[-1]
    sel = (t >= lo) & (t <= hi)
    ax.plot(t[sel], result.logs["giver_load"][sel], color=GIVER_COLOUR, label="giver wrist")
    ax.plot(t[sel], result.logs["receiver_load"][sel], color=RECEIVER_COLOUR,
            label="receiver wrist")
    ax.axhline(0.0, color="k", lw=0.8)
    _mark_events(ax, result.events)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("load along gravity [N]")
    ax.set_title(f"{result.scenario.name}: wrist force in the gravity direction")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(plt, fig, path)


def write_plots(result, out_dir) -> dict[str, Path]:
    """All three figures into ``out_dir``: ``paths.png``, ``velocities.png``,
    ``wrist_forces.png``."""
    out = Path(out_dir)
    return {
        "paths": plot_paths(result, out / "paths.png"),
        "velocities": plot_velocities(result, out / "velocities.png"),
        "wrist_forces": plot_wrist_forces(result, out / "wrist_forces.png"),
    }
