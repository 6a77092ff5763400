"""Paper-style figures: 3-D paths (Fig. 4-5), the admissible region (Fig. 3), metric bars.

Every function builds a :class:`matplotlib.figure.Figure` without pyplot (no global
state, no display needed) and returns it; :func:`save_figure` writes one atomically
and :func:`figure_to_base64` encodes one for a self-contained HTML page.
"""

from __future__ import annotations

import base64
import io
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from handover_drake.fileio import atomic_path

HUMAN_COLOR = "tab:blue"
DS_COLOR = "tab:red"
METHOD_COLORS = ("tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown")


def save_figure(fig: Figure, path, dpi: int = 120) -> None:
    """Write ``fig`` to ``path`` (format from the suffix) atomically."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")


def figure_to_base64(fig: Figure, fmt: str = "png", dpi: int = 100) -> str:
    """The figure as a base64 string, for ``<img src="data:image/png;base64,...">``."""
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _axes_3d(fig: Figure, pos=111, title: str = ""):
    ax = fig.add_subplot(pos, projection="3d")
    ax.set_xlabel("x̂ [m]")
    ax.set_ylabel("ŷ [m]")
    ax.set_zlabel("ẑ [m]")
    if title:
        ax.set_title(title, fontsize=10)
    return ax


def _draw_frames(ax, p, Q, every: int, length: float):
    from handover_drake.geometry import quaternion_to_rotation_matrix

    if Q is None or every <= 0:
        return
    R = quaternion_to_rotation_matrix(Q[::every])
    for pk, Rk in zip(p[::every], R, strict=True):
        for axis, color in zip(range(3), ("r", "g", "b"), strict=True):
            d = Rk[:, axis] * length
            ax.plot([pk[0], pk[0] + d[0]], [pk[1], pk[1] + d[1]], [pk[2], pk[2] + d[2]],
                    color=color, lw=0.8)


def plot_paths_3d(
    pairs: Sequence[tuple],
    *,
    title: str = "",
    labels=("human", "DS"),
    frames_every: int = 0,
    frame_length: float = 0.04,
    fig: Figure | None = None,
    pos=111,
) -> Figure:
    """3-D paths in the target frame as in Fig. 4: human dashed, DS solid, ∘ start, × target.

    ``pairs`` is a sequence of ``(human, model)`` where each is a ``(p, Q)`` tuple
    (``Q`` may be None). With ``frames_every > 0`` hand frames are drawn every that
    many samples (x red, y green, z blue).
    """
    fig = fig or Figure(figsize=(5.5, 4.5))
    ax = _axes_3d(fig, pos, title)
    for k, (human, model) in enumerate(pairs):
        ph, Qh = human
        pm, Qm = model
        ax.plot(*ph.T, ls="--", color=HUMAN_COLOR, lw=1.2, label=labels[0] if k == 0 else None)
        ax.plot(*pm.T, ls="-", color=DS_COLOR, lw=1.4, label=labels[1] if k == 0 else None)
        ax.scatter(*ph[0], marker="o", facecolors="none", edgecolors="k", s=25)
        _draw_frames(ax, ph, Qh, frames_every, frame_length)
        _draw_frames(ax, pm, Qm, frames_every, frame_length)
    ax.scatter(0, 0, 0, marker="x", color="k", s=50, label="target")
    ax.legend(fontsize=8, loc="upper left")
    return fig


def plot_mirroring_paths(cases: Sequence[Mapping], *, title: str = "") -> Figure:
    """Fig. 5: human paths (blue) and DS paths with mirroring on (solid) and off (dashed).

    Each case maps ``"human"``, ``"mirroring_on"``, ``"mirroring_off"`` to ``(T, 3)``
    positions in the target frame.
    """
    fig = Figure(figsize=(6, 5))
    ax = _axes_3d(fig, 111, title)
    for k, c in enumerate(cases):
        first = k == 0
        ax.plot(*np.asarray(c["human"]).T, color=HUMAN_COLOR, lw=1.3,
                label="human" if first else None)
        ax.plot(*np.asarray(c["mirroring_on"]).T, color=DS_COLOR, lw=1.3,
                label="DS, mirroring on" if first else None)
        ax.plot(*np.asarray(c["mirroring_off"]).T, color="tab:gray", ls="--", lw=1.3,
                label="DS, mirroring off" if first else None)
        ax.scatter(*np.asarray(c["human"])[0], marker="o", facecolors="none",
                   edgecolors="k", s=25)
    ax.scatter(0, 0, 0, marker="x", color="k", s=50, label="target")
    # the mirroring plane x̂ = 0
    lim = ax.get_ylim(), ax.get_zlim()
    yy, zz = np.meshgrid(np.linspace(*lim[0], 2), np.linspace(*lim[1], 2))
    ax.plot_surface(np.zeros_like(yy), yy, zz, alpha=0.08, color="k")
    ax.legend(fontsize=8, loc="upper left")
    return fig


def plot_admissible_region(result, *, n_examples: int = 6, seed: int = 0,
                           title: str = "") -> Figure:
    """Fig. 3: the admissible region (green, mean ± std of the within-P distance
    trajectories) and example distance trajectories ``{T_i, T̂_mj}`` (red).

    One panel for the position distance (m) and, with orientations, one for the
    cosine distance of the quaternions. ``result`` is a
    :class:`~handover_drake.evaluation.mirroring.MirroringResult`.
    """
    r = result.region
    channels = [("position distance [m]", r.position_mean, r.position_std,
                 result.mirrored_position)]
    if r.orientation_mean is not None:
        channels.append(("orientation cosine distance", r.orientation_mean,
                         r.orientation_std, result.mirrored_orientation))
    fig = Figure(figsize=(5.0 * len(channels), 3.4))
    rng = np.random.default_rng(seed)
    n = result.mirrored_position.shape[0]
    pick = rng.choice(n, size=min(n_examples, n), replace=False)
    for k, (label, mean, std, mirrored) in enumerate(channels):
        ax = fig.add_subplot(1, len(channels), k + 1)
        s = np.arange(mean.size)
        ax.fill_between(s, mean - std, mean + std, color="tab:green", alpha=0.35,
                        label="admissible region (mean ± std)")
        for j, idx in enumerate(pick):
            ax.plot(s, mirrored[idx], color="tab:red", lw=0.9,
                    label="{T_i, T̂_mj}" if j == 0 else None)
        ax.set_xlabel("aligned sample")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.suptitle(title or f"mirroring test: {result.inside_fraction:.0%} of samples inside",
                 fontsize=10)
    return fig


def plot_metric_bars(table: Mapping[str, Mapping[str, float]], *, title: str = "",
                     metrics=("M1", "M2", "M3")) -> Figure:
    """Grouped bars of M1-M3 for several rows (e.g. train/test, or methods)."""
    fig = Figure(figsize=(6, 3.4))
    ax = fig.add_subplot(111)
    rows = list(table)
    width = 0.8 / max(len(rows), 1)
    x = np.arange(len(metrics))
    for k, row in enumerate(rows):
        vals = [float(table[row].get(m, np.nan)) for m in metrics]
        bars = ax.bar(x + (k - (len(rows) - 1) / 2) * width, vals, width,
                      label=row, color=METHOD_COLORS[k % len(METHOD_COLORS)])
        ax.bar_label(bars, fmt="%.3f", fontsize=7)
    ax.set_xticks(x, metrics)
    ax.set_ylabel("distance (lower is better)")
    if title:
        ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    return fig


def plot_moving_target_cases(cases: Sequence[Mapping], *, max_cases: int = 4) -> Figure:
    """Recorded handovers with a moving receiver hand: taker hand (black), recorded giver
    (blue, dashed) and the giver paths each method produces (world frame, metres).

    Each case maps ``"label"``, ``"taker"``, ``"giver"`` and ``"methods"`` (a dict
    name → ``(T, 3)`` positions).
    """
    cases = list(cases)[:max_cases]
    cols = min(len(cases), 2) or 1
    rows = int(np.ceil(len(cases) / cols)) or 1
    fig = Figure(figsize=(5.2 * cols, 4.2 * rows))
    for k, c in enumerate(cases):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        ax.plot(*np.asarray(c["taker"]).T, color="k", lw=1.0, label="taker hand (target)")
        ax.plot(*np.asarray(c["giver"]).T, color=HUMAN_COLOR, ls="--", lw=1.4,
                label="giver (recorded)")
        for j, (name, path) in enumerate(c["methods"].items()):
            ax.plot(*np.asarray(path).T, color=METHOD_COLORS[j % len(METHOD_COLORS)], lw=1.2,
                    label=name)
        ax.scatter(*np.asarray(c["giver"])[0], marker="o", facecolors="none",
                   edgecolors="k", s=25)
        ax.set_title(c.get("label", ""), fontsize=8)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
    return fig


def plot_simulation_cases(results: Sequence) -> Figure:
    """Simulated handovers side by side (Table 2 cases, Fig. 12-14 style), one column each:
    hand and object paths (3-D), hand speeds, and the wrist loads along gravity with the
    joint-grasp and release instants.

    ``results`` are :class:`handover_drake.scenario.simulate.HandoverResult` objects.
    """
    n = len(results)
    fig = Figure(figsize=(4.2 * n, 10))
    for k, r in enumerate(results):
        logs, ev = r.logs, r.events
        t = np.asarray(logs["t"])
        ax = fig.add_subplot(3, n, k + 1, projection="3d")
        for key, color, label in (("giver_pose", DS_COLOR, "giver hand"),
                                  ("receiver_pose", "k", "receiver hand"),
                                  ("object_pose", "tab:green", "object")):
            if key in logs:
                ax.plot(*np.asarray(logs[key])[:, :3].T, color=color, lw=1.2, label=label)
        ax.set_title(f"{r.scenario.name} ({'success' if r.success else 'FAILED'})", fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
        ax = fig.add_subplot(3, n, n + k + 1)
        for key, color, label in (("giver_twist", DS_COLOR, "giver"),
                                  ("receiver_twist", "k", "receiver")):
            if key in logs:
                ax.plot(t, np.linalg.norm(np.asarray(logs[key])[:, :3], axis=1), color=color,
                        label=label)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("hand speed ‖v‖ [m/s]")
        ax.legend(fontsize=7)
        ax = fig.add_subplot(3, n, 2 * n + k + 1)
        for key, color, label in (("giver_load", DS_COLOR, "giver wrist"),
                                  ("receiver_load", "k", "receiver wrist")):
            if key in logs:
                ax.plot(t, np.asarray(logs[key]), color=color, label=label)
        for name, style in (("joint_grasp", ":"), ("release", "--")):
            te = ev.get(name)
            if te is not None and np.isfinite(te):
                ax.axvline(te, color="tab:gray", ls=style, lw=1, label=name.replace("_", " "))
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("load along gravity [N]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
