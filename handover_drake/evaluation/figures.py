"""Paper-style figures: 3-D paths (Fig. 4-5), the admissible region (Fig. 3), metric bars,
recorded moving-target handovers and simulated handovers side by side.

Every function builds a :class:`matplotlib.figure.Figure` without pyplot (no global
state, no display needed) and returns it, in the style of
:mod:`handover_drake.evaluation.style` (one colour per role, legends outside the data,
equal 3-D scale, every marker in the legend). :func:`save_figure` writes a 200 dpi PNG
and an SVG beside it; :func:`figure_to_base64` encodes one for a self-contained HTML page.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from handover_drake.evaluation import style
from handover_drake.evaluation.style import (
    EXCHANGE_MARKER,
    GIVER_COLOUR,
    HUMAN_COLOUR,
    HUMAN_LINESTYLE,
    METHOD_COLOURS,
    OBJECT_COLOUR,
    RECEIVER_COLOUR,
    START_MARKER,
    TARGET_COLOUR,
    TARGET_MARKER,
    figure_to_base64,
    save_figure,
)
from handover_drake.geometry import quaternion_to_rotation_matrix

#: Sets compared on one axis (train, test, ...): neutral greys, none a role colour.
SET_COLOURS = ("#4d4d4d", "#a6a6a6", "#7a7a7a", "#d0d0d0")

__all__ = [
    "figure_to_base64", "plot_admissible_region", "plot_metric_bars", "plot_mirroring_paths",
    "plot_moving_target_cases", "plot_paths_3d", "plot_simulation_cases", "save_figure",
]


def _start_handle(colour="black", label="start of a path") -> Line2D:
    return Line2D([], [], ls="none", marker="o", markersize=6, markerfacecolor="white",
                  markeredgecolor=colour, markeredgewidth=1.6, label=label)


def _target_handle(label="target (origin of the target frame)") -> Line2D:
    return Line2D([], [], ls="none", marker="x", markersize=8, markeredgewidth=2.0,
                  color=TARGET_COLOUR, label=label)


def _draw_frames(ax, p, Q, every: int, length: float):
    if Q is None or every <= 0:
        return False
    style.draw_frames(ax, p[::every], quaternion_to_rotation_matrix(Q[::every]), length, lw=0.8)
    return True


def plot_paths_3d(
    pairs: Sequence[tuple],
    *,
    title: str = "",
    labels=("human demonstration", "DS rollout"),
    frames_every: int = 0,
    frame_length: float = 0.04,
    fig: Figure | None = None,
    pos=111,
) -> Figure:
    """3-D paths in the target frame as in Fig. 4: human dashed, DS solid (the giver's
    colour), ∘ start, × target (the frame's origin).

    ``pairs`` is a sequence of ``(human, model)`` where each is a ``(p, Q)`` tuple
    (``Q`` may be None). With ``frames_every > 0`` hand frames are drawn every that
    many samples (their axis colours are in the legend).
    """
    fig = fig or style.new_figure(6.8, 4.8)
    ax = style.axes_3d(fig, pos, title, labels=("x̂", "ŷ", "ẑ"))
    frames = False
    pts = [np.zeros((1, 3))]
    for k, (human, model) in enumerate(pairs):
        ph, Qh = human
        pm, Qm = model
        ax.plot(*ph.T, ls=HUMAN_LINESTYLE, color=HUMAN_COLOUR, lw=1.3,
                label=labels[0] if k == 0 else None)
        ax.plot(*pm.T, ls="-", color=GIVER_COLOUR, lw=1.5, label=labels[1] if k == 0 else None)
        ax.scatter(*ph[0], edgecolors="black", **START_MARKER)
        frames |= _draw_frames(ax, ph, Qh, frames_every, frame_length)
        frames |= _draw_frames(ax, pm, Qm, frames_every, frame_length)
        pts += [ph, pm]
    ax.scatter(0, 0, 0, **TARGET_MARKER)
    style.set_equal_3d(ax, np.vstack(pts))
    handles, names = ax.get_legend_handles_labels()
    extra = [_start_handle(), _target_handle()]
    if frames:
        extra += style.frame_legend_handles()
    style.legend_outside(ax, handles + extra, names + [e.get_label() for e in extra])
    return fig


def plot_mirroring_paths(cases: Sequence[Mapping], *, title: str = "",
                         label: str = "human demonstration") -> Figure:
    """Fig. 5: demonstrated paths (dashed, labelled ``label``) and DS paths with mirroring
    on (solid, the giver's colour) and off (dotted, grey), in the target frame; the
    mirroring plane x̂ = 0 shaded.

    Each case maps ``"human"``, ``"mirroring_on"``, ``"mirroring_off"`` to ``(T, 3)``
    positions in the target frame.
    """
    fig = style.new_figure(6.8, 4.8)
    ax = style.axes_3d(fig, 111, title, labels=("x̂", "ŷ", "ẑ"))
    pts = [np.zeros((1, 3))]
    for k, c in enumerate(cases):
        first = k == 0
        h, on, off = (np.asarray(c[key]) for key in ("human", "mirroring_on", "mirroring_off"))
        ax.plot(*h.T, color=HUMAN_COLOUR, ls=HUMAN_LINESTYLE, lw=1.3,
                label=label if first else None)
        ax.plot(*on.T, color=GIVER_COLOUR, lw=1.5, label="DS, mirroring on" if first else None)
        ax.plot(*off.T, color="#7f7f7f", ls=(0, (1, 1.2)), lw=1.5,
                label="DS, mirroring off" if first else None)
        ax.scatter(*h[0], edgecolors="black", **START_MARKER)
        pts += [h, on, off]
    ax.scatter(0, 0, 0, **TARGET_MARKER)
    style.set_equal_3d(ax, np.vstack(pts))
    # the mirroring plane x̂ = 0 over the (equal) y-z limits
    yy, zz = np.meshgrid(np.linspace(*ax.get_ylim(), 2), np.linspace(*ax.get_zlim(), 2))
    ax.plot_surface(np.zeros_like(yy), yy, zz, alpha=0.08, color="black")
    handles, names = ax.get_legend_handles_labels()
    extra = [_start_handle(), _target_handle(),
             Line2D([], [], color="black", alpha=0.25, lw=6, label="mirroring plane x̂ = 0")]
    style.legend_outside(ax, handles + extra, names + [e.get_label() for e in extra])
    return fig


def plot_admissible_region(result, *, n_examples: int = 6, seed: int = 0,
                           title: str = "") -> Figure:
    """Fig. 3: the admissible region (grey band, mean ± std of the within-P distance
    trajectories) and example distance trajectories ``{T_i, T̂_mj}`` (purple).

    One panel for the position distance (m) and, with orientations, one for the
    cosine distance of the quaternions. ``result`` is a
    :class:`~handover_drake.evaluation.mirroring.MirroringResult`.
    """
    r = result.region
    channels = [("position distance [m]", r.position_mean, r.position_std,
                 result.mirrored_position)]
    if r.orientation_mean is not None:
        channels.append(("orientation distance 1 − |Q₁ᵀQ₂|", r.orientation_mean,
                         r.orientation_std, result.mirrored_orientation))
    fig = style.new_figure(4.4 * len(channels), 3.6)
    rng = np.random.default_rng(seed)
    n = result.mirrored_position.shape[0]
    pick = rng.choice(n, size=min(n_examples, n), replace=False)
    axes = []
    for k, (label, mean, std, mirrored) in enumerate(channels):
        ax = fig.add_subplot(1, len(channels), k + 1)
        s = np.arange(mean.size)
        ax.fill_between(s, mean - std, mean + std, color="#9e9e9e", alpha=0.45, lw=0,
                        label="admissible region (mean ± std within P)")
        for j, idx in enumerate(pick):
            ax.plot(s, mirrored[idx], color="#9467bd", lw=0.9,
                    label=f"{len(pick)} of the {n} trajectories {{T_i, T̂_mj}}" if j == 0
                    else None)
        ax.set_xlabel("aligned sample")
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
        style.style_axes(ax)
        axes.append(ax)
    fig.subplots_adjust(wspace=0.3, top=0.86)
    fig.suptitle(title or f"mirroring test: {result.inside_fraction:.0%} of samples inside",
                 fontsize=style.FONT_SIZE + 1)
    style.legend_outside(fig, *style.unique_legend_entries(axes), where="below", ncol=2)
    return fig


def plot_metric_bars(table: Mapping[str, Mapping[str, float]], *, title: str = "",
                     metrics=("M1", "M2", "M3"), colours: Sequence[str] | None = None) -> Figure:
    """Grouped bars of M1-M3 for several rows (train/test sets in greys, or methods in
    :data:`~handover_drake.evaluation.style.METHOD_COLOURS`, the first one the stable DS),
    each bar labelled with its value; the legend is right of the axes."""
    rows = list(table)
    if colours is None:
        methods = any("DS" in r or "GMR" in r for r in rows)
        colours = METHOD_COLOURS if methods else SET_COLOURS
    fig = style.new_figure(6.8, 3.4)
    ax = fig.add_subplot(111)
    width = 0.8 / max(len(rows), 1)
    x = np.arange(len(metrics))
    top = 0.0
    for k, row in enumerate(rows):
        vals = [float(table[row].get(m, np.nan)) for m in metrics]
        bars = ax.bar(x + (k - (len(rows) - 1) / 2) * width, vals, width * 0.95,
                      label=row, color=colours[k % len(colours)], edgecolor="white", lw=0.5)
        ax.bar_label(bars, fmt="%.3f", fontsize=6.5, rotation=90, padding=2)
        top = max(top, np.nanmax(vals) if np.isfinite(vals).any() else 0.0)
    ax.set_xticks(x, metrics)
    ax.set_ylim(0, top * 1.22 if top > 0 else 1.0)
    ax.set_ylabel("distance to the human (lower is closer)")
    if title:
        ax.set_title(title)
    style.style_axes(ax)
    ax.grid(axis="x", visible=False)
    style.legend_outside(ax)
    return fig


def plot_moving_target_cases(cases: Sequence[Mapping], *, max_cases: int = 4) -> Figure:
    """Recorded handovers with a moving receiver hand (world frame, metres): the taker's
    hand (green), the giver's DS target (the taker's hand plus the constant offset, red
    dotted, × where it ends), the recorded giver (dashed) and the giver path each method
    produces (solid; the stable DS in the giver's blue).

    Each case maps ``"label"``, ``"taker"``, ``"giver"``, ``"methods"`` (a dict name →
    ``(T, 3)`` positions) and, optionally, ``"target"`` (the DS target, ``(T, 3)``).
    """
    cases = list(cases)[:max_cases]
    cols = min(len(cases), 2) or 1
    rows = int(np.ceil(len(cases) / cols)) or 1
    fig = style.new_figure(4.3 * cols + 2.6, 4.0 * rows)
    axes = []
    for k, c in enumerate(cases):
        ax = style.axes_3d(fig, (rows, cols, k + 1), c.get("label", ""))
        ax.title.set_size(style.FONT_SIZE - 1)
        taker, giver = np.asarray(c["taker"]), np.asarray(c["giver"])
        pts = [taker, giver]
        ax.plot(*taker.T, color=RECEIVER_COLOUR, lw=1.4, label="taker's hand (recorded)")
        ax.scatter(*taker[0], edgecolors=RECEIVER_COLOUR, **START_MARKER)
        if c.get("target") is not None:
            target = np.asarray(c["target"])
            ax.plot(*target.T, color=TARGET_COLOUR, ls=(0, (1, 1)), lw=1.4,
                    label="DS target: taker's hand + offset")
            ax.scatter(*target[-1], **TARGET_MARKER)
            pts.append(target)
        ax.plot(*giver.T, color=HUMAN_COLOUR, ls=HUMAN_LINESTYLE, lw=1.5,
                label="giver's hand (recorded)")
        for j, (name, path) in enumerate(c["methods"].items()):
            path = np.asarray(path)
            ax.plot(*path.T, color=METHOD_COLOURS[j % len(METHOD_COLOURS)], lw=1.2,
                    label=f"giver: {name}")
            pts.append(path)
        ax.scatter(*giver[0], edgecolors="black", **START_MARKER)
        style.set_equal_3d(ax, np.vstack(pts))
        axes.append(ax)
    handles, labels = style.unique_legend_entries(axes)
    extra = [_start_handle(label="start (giver black, taker green)")]
    if any(c.get("target") is not None for c in cases):
        extra.append(_target_handle("the DS target at the end"))
    fig.subplots_adjust(left=0.0, right=0.74, wspace=0.15, hspace=0.2)
    fig.legend(handles + extra, labels + [e.get_label() for e in extra], loc="center left",
               bbox_to_anchor=(0.75, 0.5), fontsize=style.FONT_SIZE - 1, frameon=False)
    return fig


def plot_simulation_cases(results: Sequence) -> Figure:
    """Simulated handovers side by side (Table 2 cases, Fig. 12-14 style), one column each:
    hand and object paths (3-D, equal scale), hand speeds, and the wrist loads along
    gravity with the event instants; one legend for all, below the figure.

    ``results`` are :class:`handover_drake.scenario.simulate.HandoverResult` objects.
    """
    n = len(results)
    fig = style.new_figure(3.9 * n, 9.6)
    axes = []
    for k, r in enumerate(results):
        logs, ev = r.logs, r.events
        t = np.asarray(logs["t"])
        ax = style.axes_3d(fig, (3, n, k + 1))
        pts = []
        for key, colour, label in (("giver_pose", GIVER_COLOUR, "giver's hand"),
                                   ("receiver_pose", RECEIVER_COLOUR, "receiver's hand"),
                                   ("object_pose", OBJECT_COLOUR, "object")):
            if key in logs:
                p = np.asarray(logs[key])[:, :3]
                ax.plot(*p.T, color=colour, lw=1.3, label=label)
                ax.scatter(*p[0], edgecolors=colour, **START_MARKER)
                pts.append(p)
        if getattr(r, "exchange_pose", None) is not None:
            ax.scatter(*np.asarray(r.exchange_pose)[:3], **EXCHANGE_MARKER)
        outcome = "handed over" if r.success else "not handed over"
        ax.set_title(f"{r.scenario.name} ({outcome})", fontsize=style.FONT_SIZE)
        if pts:
            style.set_equal_3d(ax, np.vstack(pts))
        axes.append(ax)
        ax = fig.add_subplot(3, n, n + k + 1)
        for key, colour, label in (("giver_twist", GIVER_COLOUR, "giver's hand"),
                                   ("receiver_twist", RECEIVER_COLOUR, "receiver's hand")):
            if key in logs:
                ax.plot(t, np.linalg.norm(np.asarray(logs[key])[:, :3], axis=1), color=colour,
                        label=label)
        style.mark_events(ax, ev)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("hand speed ‖v‖ [m/s]")
        ax.set_xlim(0, t[-1] if len(t) else 1)
        style.style_axes(ax)
        axes.append(ax)
        ax = fig.add_subplot(3, n, 2 * n + k + 1)
        for key, colour, label in (("giver_load", GIVER_COLOUR, "giver's hand"),
                                   ("receiver_load", RECEIVER_COLOUR, "receiver's hand")):
            if key in logs:
                ax.plot(t, np.asarray(logs[key]), color=colour, label=label)
        style.mark_events(ax, ev)
        ax.axhline(0.0, color="black", lw=0.5)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("wrist load along gravity [N]")
        ax.set_xlim(0, t[-1] if len(t) else 1)
        style.style_axes(ax)
        axes.append(ax)
    fig.subplots_adjust(hspace=0.35, wspace=0.4, bottom=0.1)
    handles, labels = style.unique_legend_entries(axes)
    handles += [_start_handle(label="start of a path"),
                Line2D([], [], ls="none", marker="*", markersize=11, color=TARGET_COLOUR,
                       markeredgecolor="black", markeredgewidth=0.6,
                       label="exchange site (giver's hand at the joint grasp)")]
    labels += [h.get_label() for h in handles[len(labels):]]
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.06),
               ncol=min(4, max(2, n + 1)), fontsize=style.FONT_SIZE - 1, frameon=False)
    return fig
