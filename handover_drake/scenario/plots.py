"""The paper's figure kinds for one simulated handover, as 200 dpi PNG plus SVG files.

- :func:`plot_paths`: 3-D paths of both hands with orientation frames along them, the
  giver's DS target and the exchange site (figures 7, 12, 15, 18);
- :func:`plot_velocities`: Euclidean norms of the linear and angular velocities of both
  hands with the event times (figures 9, 13, 16, 19);
- :func:`plot_wrist_forces`: the load each wrist senses along gravity, gripper weight
  subtracted, over the whole run with the event times (figures 10, 14, 17, 20).

Colours, markers and event lines are those of :mod:`handover_drake.evaluation.style`
(giver blue, receiver green, object orange, target red, as in every figure of the
package); every marker and line is in the legend, outside the data. Every file is
written atomically.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform

from handover_drake import geometry as geo
from handover_drake.evaluation import style
from handover_drake.evaluation.style import (
    EXCHANGE_MARKER,
    GIVER_COLOUR,
    RECEIVER_COLOUR,
    START_MARKER,
    TARGET_COLOUR,
)
from handover_drake.scenario.frames import hand_target_offset

HANDS = (("giver", GIVER_COLOUR, "giver's hand (robot)"),
         ("receiver", RECEIVER_COLOUR, "receiver's hand"))


def _approach_end(result) -> int:
    """Index of the last sample of the approaching phase (the joint grasp, or the end)."""
    t = result.logs["t"]
    tj = result.events.get("joint_grasp", math.nan)
    if not math.isfinite(tj):
        return len(t)
    return int(np.searchsorted(t, tj)) + 1


def giver_target_positions(result) -> np.ndarray | None:
    """Positions (T, 3) of the giver's DS target over the run, world frame, m.

    Moving and mixed targets (Table 2): the receiver's hand composed with the constant
    offset of section 3 (:func:`~handover_drake.scenario.builder.hand_target_offset`);
    a fixed target: the exchange site the scenario names (one row). None if unknown.
    """
    s = result.scenario
    if s.target_case == "fixed":
        xyz = getattr(getattr(s, "exchange_site", None), "xyz", None)
        return None if xyz is None else np.asarray(xyz, float).reshape(1, 3)
    X_TD = hand_target_offset(s.grasp_separation, giver=True)
    out = []
    for x in result.logs["receiver_pose"]:
        X_WT = RigidTransform(Quaternion(x[3:] / np.linalg.norm(x[3:])), x[:3])
        out.append((X_WT @ X_TD).translation())
    return np.asarray(out)


def plot_paths(result, path, n_frames: int = 8, frame_length: float = 0.04) -> list[Path]:
    """3-D paths of both hands during the approach (until the joint grasp), with
    orientation frames at ``n_frames`` instants, the giver's DS target (dotted red; for a
    moving target the receiver's hand plus the offset, ending at ×) and the exchange site
    (red star). Equal scale on x, y and z. Returns the PNG and SVG paths."""
    fig = style.new_figure(7.4, 5.2)
    ax = style.axes_3d(fig, 111, f"{result.scenario.name}: 3-D oriented paths of the approach")
    k = max(_approach_end(result), 2)
    pts = []
    for key, colour, label in HANDS:
        pose = result.logs[f"{key}_pose"][:k]
        ax.plot(pose[:, 0], pose[:, 1], pose[:, 2], color=colour, label=label, lw=2.2)
        ax.scatter(*pose[0, :3], edgecolors=colour, depthshade=False, **START_MARKER)
        idx = np.linspace(0, len(pose) - 1, n_frames).astype(int)
        style.draw_frames(ax, pose[idx, :3], geo.quaternion_to_rotation_matrix(pose[idx, 3:]),
                          frame_length)
        pts.append(pose[:, :3])
    target = giver_target_positions(result)
    extra = []
    if target is not None:
        target = target[:k]
        if len(target) > 1:
            ax.plot(*target.T, color=TARGET_COLOUR, ls=(0, (1, 1)), lw=1.6,
                    label="giver's DS target (receiver's hand + offset)")
        ax.scatter(*target[-1], depthshade=False, **style.TARGET_MARKER)
        extra.append(Line2D([], [], ls="none", marker="x", markersize=8, markeredgewidth=2,
                            color=TARGET_COLOUR, label="giver's DS target at the joint grasp"))
        pts.append(target)
    if result.exchange_pose is not None:
        p = result.exchange_pose[:3]
        ax.scatter([p[0]], [p[1]], [p[2]], depthshade=False, **EXCHANGE_MARKER)
        extra.append(Line2D([], [], ls="none", marker="*", markersize=12, color=TARGET_COLOUR,
                            markeredgecolor="black", markeredgewidth=0.6,
                            label="exchange site (giver's hand at the joint grasp)"))
    style.set_equal_3d(ax, np.vstack(pts))
    handles, labels = ax.get_legend_handles_labels()
    extra = [Line2D([], [], ls="none", marker="o", markersize=6, markerfacecolor="white",
                    markeredgecolor="black", markeredgewidth=1.6,
                    label="start (in the hand's colour)"), *extra,
             *style.frame_legend_handles()]
    style.legend_outside(ax, handles + extra, labels + [e.get_label() for e in extra])
    return style.save_figure(fig, path)


def plot_velocities(result, path) -> list[Path]:
    """Norms of the hands' linear (m/s) and angular (rad/s) velocities over the whole run,
    with the event times as vertical lines (explained in the legend)."""
    fig = style.new_figure(7.6, 5.0)
    axes = fig.subplots(2, 1, sharex=True)
    t = result.logs["t"]
    for key, colour, label in HANDS:
        V = result.logs[f"{key}_twist"]
        axes[0].plot(t, np.linalg.norm(V[:, :3], axis=1), color=colour, label=label)
        axes[1].plot(t, np.linalg.norm(V[:, 3:], axis=1), color=colour, label=label)
    axes[0].set_ylabel("‖v‖ [m/s]")
    axes[1].set_ylabel("‖ω‖ [rad/s]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        style.mark_events(ax, result.events)
        ax.set_xlim(0.0, float(t[-1]) if len(t) else 1.0)
        ax.set_ylim(bottom=0.0)
        style.style_axes(ax)
    axes[0].set_title(f"{result.scenario.name}: hand velocity norms")
    style.legend_outside(axes[0], *style.unique_legend_entries([axes[0]]))
    fig.subplots_adjust(hspace=0.12)
    return style.save_figure(fig, path)


def plot_wrist_forces(result, path) -> list[Path]:
    """Load along gravity at both wrists (N, gripper weight subtracted) over the whole run,
    with the event times as vertical lines.

    The load port is sampled, so it reads 0 N until the plant's first step (t = 0)."""
    fig = style.new_figure(7.6, 3.8)
    ax = fig.add_subplot(111)
    t = result.logs["t"]
    for key, colour, label in HANDS:
        ax.plot(t, result.logs[f"{key}_load"], color=colour, label=label)
    ax.axhline(0.0, color="black", lw=0.8)
    style.mark_events(ax, result.events)
    ax.set_xlim(0.0, float(t[-1]) if len(t) else 1.0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("load along gravity [N]")
    ax.set_title(f"{result.scenario.name}: wrist force in the gravity direction")
    style.style_axes(ax)
    style.legend_outside(ax)
    return style.save_figure(fig, path)


def write_plots(result, out_dir) -> dict[str, Path]:
    """All three figures into ``out_dir``: ``paths``, ``velocities``, ``wrist_forces``, each
    as a 200 dpi ``.png`` and an ``.svg``. Returns name → path (``paths``, ``paths_svg``,
    ...)."""
    out = Path(out_dir)
    files: dict[str, Path] = {}
    for name, fn in (("paths", plot_paths), ("velocities", plot_velocities),
                     ("wrist_forces", plot_wrist_forces)):
        png, svg = fn(result, out / f"{name}.png")
        files[name] = png
        files[f"{name}_svg"] = svg
    return files
