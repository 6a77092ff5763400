"""The comparison's two figures, one panel per scene shown (:func:`figure_scenes`), every
policy in its colour of :data:`~handover_drake.evaluation.style.METHOD_COLOURS` (the
paper's first, in the giver's blue):

- :func:`plot_paths` (``paths.png`` + ``.svg``): the giver's 3-D path over the approach (from
  the start to the joint grasp), with the recorded human giver of the same handover where
  the scene replays one;
- :func:`plot_speeds` (``speeds.png`` + ``.svg``): the giver's smoothed linear speed over the
  approach, with the recorded human giver's.

A run that did not hand over is drawn dotted; every marker and line style is in the
legend, below the panels. The style is :mod:`handover_drake.evaluation.style`'s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from handover_drake.evaluation import style
from handover_drake.evaluation.style import HUMAN_COLOUR, HUMAN_LINESTYLE, METHOD_COLOURS

#: Line style of a run that did not hand over.
FAILED_LINESTYLE = (0, (1, 1.2))
#: Panels per row.
COLUMNS = 3


def figure_scenes(scenes) -> list:
    """The scenes with a panel: the first of each preset and the first STL receiver, in the
    scenes' order."""
    shown, presets = [], set()
    stl_shown = False
    for scene in scenes:
        if scene.preset not in presets:
            shown.append(scene)
            presets.add(scene.preset)
        elif scene.replay_file and not stl_shown:
            shown.append(scene)
            stl_shown = True
    return shown


def _colours(policies) -> dict:
    return {p: METHOD_COLOURS[i % len(METHOD_COLOURS)] for i, p in enumerate(policies)}


def _runs_of(runs, scene_id) -> dict:
    return {r["policy"]: r for r in runs if r["scene"] == scene_id}


def _human_of(runs: dict):
    return next((r["human"] for r in runs.values() if r.get("human") is not None), None)


def _has_joint_grasp(run) -> bool:
    return run.get("time_to_joint_grasp") is not None and np.isfinite(
        run["time_to_joint_grasp"])


def _legend(fig, policies, with_human: bool) -> None:
    colours = _colours(policies)
    handles = [Line2D([], [], color=colours[p], lw=2.0, label=p) for p in policies]
    handles += [
        Line2D([], [], color="black", lw=1.6, ls=FAILED_LINESTYLE,
               label="dotted: the run did not hand over"),
        Line2D([], [], ls="none", marker="o", markersize=6, markerfacecolor="white",
               markeredgecolor="black", markeredgewidth=1.6, label="start"),
        Line2D([], [], ls="none", marker="o", markersize=6, color="black",
               label="joint grasp (end of the approach)"),
        Line2D([], [], ls="none", marker="s", markersize=6, markerfacecolor="white",
               markeredgecolor="black", label="end of the run, no joint grasp"),
    ]
    if with_human:
        handles.append(Line2D([], [], color=HUMAN_COLOUR, ls=HUMAN_LINESTYLE, lw=1.6,
                              label="recorded human giver (same handover)"))
    style.legend_outside(fig, handles, [h.get_label() for h in handles], where="below",
                         ncol=3)


def _grid(n: int) -> tuple[int, int]:
    """Rows and columns of ``n`` panels."""
    return max(1, -(-n // COLUMNS)), max(1, min(n, COLUMNS))


def plot_paths(runs, scenes, policies, path, reference: str | None = None) -> list[Path]:
    """The giver's approach paths per scene shown, each policy's and the recorded human
    giver's (shifted to end where the reference policy's path ends, the exchange the DTW
    figure aligns to). Equal scale on x, y and z. Returns the PNG and SVG paths."""
    shown = figure_scenes(scenes)
    reference = reference or policies[0]
    colours = _colours(policies)
    rows, cols = _grid(len(shown))
    fig = style.new_figure(4.2 * cols, 3.9 * rows + 1.2)
    any_human = False
    for k, scene in enumerate(shown):
        ax = style.axes_3d(fig, (rows, cols, k + 1), scene.id)
        by_policy = _runs_of(runs, scene.id)
        points = []
        for policy in policies:
            run = by_policy.get(policy)
            if run is None or run.get("trace") is None:
                continue
            p = np.asarray(run["trace"]["p"])
            ax.plot(*p.T, color=colours[policy], lw=1.8,
                    ls="-" if run["success"] else FAILED_LINESTYLE)
            ax.scatter(*p[0], edgecolors=colours[policy], depthshade=False,
                       **style.START_MARKER)
            end = dict(marker="o", s=28, color=colours[policy]) if _has_joint_grasp(run) \
                else dict(marker="s", s=28, facecolors="white", edgecolors=colours[policy])
            ax.scatter(*p[-1], depthshade=False, **end)
            points.append(p)
        human = _human_of(by_policy)
        if human is not None:
            q = np.asarray(human["p"])
            ref = by_policy.get(reference)
            if ref is not None and ref.get("trace") is not None:
                q = q + (np.asarray(ref["trace"]["p"])[-1] - q[-1])
            ax.plot(*q.T, color=HUMAN_COLOUR, ls=HUMAN_LINESTYLE, lw=1.4)
            points.append(q)
            any_human = True
        if points:
            style.set_equal_3d(ax, np.vstack(points))
    fig.suptitle("The giver's path from the start to the joint grasp, per policy",
                 fontsize=style.FONT_SIZE + 2)
    _legend(fig, policies, any_human)
    return style.save_figure(fig, path)


def plot_speeds(runs, scenes, policies, path) -> list[Path]:
    """The giver's smoothed linear speed over the approach per scene shown, each policy's
    and the recorded human giver's (its time from the replay's start). Returns the PNG and
    SVG paths."""
    shown = figure_scenes(scenes)
    colours = _colours(policies)
    rows, cols = _grid(len(shown))
    fig = style.new_figure(4.0 * cols, 2.9 * rows + 1.2)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    any_human = False
    for k, scene in enumerate(shown):
        ax = axes[k]
        by_policy = _runs_of(runs, scene.id)
        for policy in policies:
            run = by_policy.get(policy)
            if run is None or run.get("trace") is None:
                continue
            t, v = np.asarray(run["trace"]["t"]), np.asarray(run["trace"]["speed"])
            ax.plot(t, v, color=colours[policy], lw=1.5,
                    ls="-" if run["success"] else FAILED_LINESTYLE)
            if _has_joint_grasp(run):
                ax.plot(t[-1], v[-1], "o", color=colours[policy], markersize=4)
            else:
                ax.plot(t[-1], v[-1], "s", markerfacecolor="white",
                        markeredgecolor=colours[policy], markersize=4)
        human = _human_of(by_policy)
        if human is not None:
            ax.plot(human["t"], human["speed"], color=HUMAN_COLOUR, ls=HUMAN_LINESTYLE,
                    lw=1.3)
            any_human = True
        ax.set_title(scene.id)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("giver ‖v‖ [m/s]")
        ax.set_xlim(left=0.0)
        ax.set_ylim(bottom=0.0)
        style.style_axes(ax)
    for ax in axes[len(shown):]:
        ax.set_visible(False)
    fig.suptitle("The giver's speed from the start to the joint grasp, per policy",
                 fontsize=style.FONT_SIZE + 2)
    fig.subplots_adjust(hspace=0.55, wspace=0.3)
    _legend(fig, policies, any_human)
    return style.save_figure(fig, path)
