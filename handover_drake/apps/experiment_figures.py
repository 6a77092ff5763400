"""The figures of the experiments of :mod:`handover_drake.apps.experiments`: Table 1 and
Fig. 5 (metric bars, paths in the target frame, mirroring on and off), the moving-target
test, the mirroring test, the simulated cases three per figure, and the paper's Fig. 7-10
for Table 2's three cases side by side. Each function takes an experiment's result and
returns matplotlib figures; the experiments write them."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from handover_drake import geometry
from handover_drake.evaluation.figures import (
    plot_admissible_region,
    plot_metric_bars,
    plot_mirroring_paths,
    plot_moving_target_cases,
    plot_paths_3d,
    plot_simulation_cases,
)
from handover_drake.evaluation.style import GIVER_COLOUR, RECEIVER_COLOUR
from handover_drake.scenario.approach import approach_end, hand_speeds, smoothed

# ---------------------------------------------------------------------------
# The experiments of section 4 and the simulated cases
# ---------------------------------------------------------------------------


def figure5_cases(result: dict, max_cases: int = 4) -> list[dict]:
    """Paths of :func:`~handover_drake.apps.experiments.figure5` in the form
    :func:`~handover_drake.evaluation.figures.plot_mirroring_paths` takes."""
    off, on = result["mirroring_off"].cases, result["mirroring_on"].cases
    return [
        {"human": a["human"][0], "mirroring_on": b["model"][0], "mirroring_off": a["model"][0]}
        for a, b in list(zip(off, on, strict=True))[:max_cases]
    ]


#: What a demonstration is, by where it came from (its ``meta``): the figures' legend.
SOURCE_LABELS = {"synthetic": "synthetic demonstration",
                 "robottasks": "robot demonstration (kinesthetic)",
                 "kth": "recorded person", "stl": "recorded person",
                 "lasa": "recorded person (handwriting)", "csv": "recorded demonstration"}


def demonstration_label(demos) -> str:
    """The legend label of ``demos`` by their source: synthetic, a robot taught
    kinesthetically, a recorded person (or "recorded demonstration" for a user's CSV files,
    whose source the files do not say); "demonstration" for a mix."""
    kinds = {"synthetic" if d.meta.get("synthetic") else d.meta.get("format", "csv")
             for d in demos}
    return SOURCE_LABELS.get(kinds.pop(), "demonstration") if len(kinds) == 1 else "demonstration"


def evaluation_figures(table1_result: dict, figure5_result: dict | None = None, *,
                       source: str = "demonstration") -> dict:
    """Table 1's metric bars and each set's first paths (the demonstration dashed, labelled
    ``source`` (:func:`demonstration_label`), DS solid, target frame, hand frames along them
    when there are orientations); Fig. 5's paths with mirroring on and off when
    ``figure5_result`` is given."""
    figures = {"table1": plot_metric_bars({k: v.as_dict() for k, v in table1_result.items()},
                                          title="Table 1: M1-M3 on the train and test sets")}
    for name, evaluation in table1_result.items():
        pairs = [(c["human"], c["model"]) for c in evaluation.cases[:4]]
        every = max(len(pairs[0][0][0]) // 6, 1) if pairs and pairs[0][0][1] is not None else 0
        figures[f"paths_{name}"] = plot_paths_3d(
            pairs, title=f"{name} set: {source} (dashed) and DS (solid), target frame",
            labels=(source, "DS rollout"), frames_every=every)
    if figure5_result is not None:
        figures["figure5"] = plot_mirroring_paths(
            figure5_cases(figure5_result), label=source,
            title="untrained half-space x̂ > 0: mirroring on vs off")
    return figures


def moving_target_cases(result, max_cases: int = 4) -> list[dict]:
    """The first test handovers of a moving-target result in the form
    :func:`~handover_drake.evaluation.figures.plot_moving_target_cases` takes."""
    names = list(result.methods)
    first = result.methods[names[0]].cases
    return [{"label": case["label"].rsplit("/", 1)[-1],
             "taker": case["world"]["target"] - result.info["target_offset_m"],
             "giver": case["world"]["giver"], "target": case["world"]["target"],
             "methods": {n: result.methods[n].cases[k]["world"]["model"] for n in names}}
            for k, case in enumerate(first[:max_cases])]


def moving_target_figures(result) -> dict:
    """The moving-target test's metric bars per method and its first test handovers."""
    return {
        "moving_target_metrics": plot_metric_bars(
            {k: v.as_dict() for k, v in result.methods.items()},
            title="moving receiver hand (STL KTH, test pairs): position-only M1-M3"),
        "moving_target_paths": plot_moving_target_cases(moving_target_cases(result)),
    }


def mirroring_figures(result, source: str) -> dict:
    """The mirroring test's admissible region with the mirrored samples."""
    return {"admissible_region": plot_admissible_region(
        result, title=f"{source}: {result.inside_fraction:.0%} of mirrored samples inside "
                      f"(within-P: {result.within_inside_fraction:.0%})")}


def simulation_groups(results: list) -> dict[str, list]:
    """The simulated cases three per figure: ``{"simulation_1": results[:3], ...}``."""
    return {f"simulation_{k // 3 + 1}": results[k:k + 3] for k in range(0, len(results), 3)}


def table2_results(results: list) -> list:
    """The results of :data:`TABLE2_CASES` among ``results``, in the paper's order."""
    by_name = {r.scenario.name: r for r in results}
    return [by_name[c] for c in TABLE2_CASES if c in by_name]


def simulation_figures(results: list) -> dict:
    """The simulated cases three per figure, and Fig. 7-10 when all of Table 2's cases ran."""
    figures = {name: plot_simulation_cases(group)
               for name, group in simulation_groups(results).items()}
    cases = table2_results(results)
    if len(cases) == len(TABLE2_CASES):
        figures.update(three_case_figures(cases))
    return figures


# ---------------------------------------------------------------------------
# The three cases of Table 2 side by side (Fig. 7-10)
# ---------------------------------------------------------------------------

#: The presets of Table 2's cases 1-3, in the paper's order.
TABLE2_CASES = ("moving", "mixed", "fixed")
_CASE_TITLES = {"moving": "Case 1: moving target", "mixed": "Case 2: mixed target",
                "fixed": "Case 3: fixed target"}


def _approach_slice(result) -> slice:
    return slice(0, approach_end(result.logs["t"], result.events))


def _case_title(result) -> str:
    return _CASE_TITLES.get(result.scenario.name, result.scenario.name)


def _panels(n: int, rows: int = 1, projection=None, height: float = 4.2):
    fig = Figure(figsize=(4.6 * n, height * rows))
    axes = [[fig.add_subplot(rows, n, r * n + k + 1, projection=projection) for k in range(n)]
            for r in range(rows)]
    return fig, axes


def _paths_panel(ax, result, frames: bool) -> None:
    approach = _approach_slice(result)
    logs = result.logs
    for key, colour, label in (("giver_pose", GIVER_COLOUR, "giver hand"),
                               ("receiver_pose", RECEIVER_COLOUR, "receiver hand")):
        pose = np.asarray(logs[key])[approach]
        ax.plot(*pose[:, :3].T, color=colour, lw=1.5, label=label)
        ax.scatter(*pose[0, :3], color=colour, marker="o", s=18)
        if frames:  # about ten hand frames along the path (x red, y green, z blue)
            step = max(1, len(pose) // 10)
            R = geometry.quaternion_to_rotation_matrix(pose[::step, 3:])
            for axis, c in zip(range(3), ("r", "g", "b"), strict=True):
                ax.quiver(*pose[::step, :3].T, *R[:, :, axis].T, length=0.04, color=c,
                          lw=0.7, normalize=True)
    if result.scenario.target_case in ("mixed", "fixed"):
        site = np.asarray(result.scenario.exchange_site.xyz, float)
        ax.scatter(*site, color="gold", edgecolor="k", s=60, label="exchange site (giver)")
    if result.exchange_pose is not None:
        ax.scatter(*result.exchange_pose[:3], color="k", marker="x", s=40, label="joint grasp")
    both = np.vstack([np.asarray(logs[k])[approach, :3] for k in ("giver_pose", "receiver_pose")])
    centre, half = both.mean(axis=0), 0.55 * np.ptp(both, axis=0).max() + 0.02
    for set_lim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        set_lim(c - half, c + half)  # equal scales: the bends are seen as they are
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(_case_title(result), fontsize=10)


def plot_case_paths_with_frames(results):
    """Fig. 7: 3-D paths of both hands during the approach (start to joint grasp), with the
    hand frames along them, one panel per case (world frame, m)."""
    return _paths_figure(results, frames=True)


def plot_case_paths(results):
    """Fig. 8: 3-D paths of both hands during the approach, without frames, one panel per
    case, with the exchange site of cases 2-3 and the joint-grasp position (m)."""
    return _paths_figure(results, frames=False)


def _paths_figure(results, frames: bool):
    fig, (axes,) = _panels(len(results), projection="3d", height=4.6)
    for ax, r in zip(axes, results, strict=True):
        _paths_panel(ax, r, frames=frames)
    axes[0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def plot_case_speeds(results):
    """Fig. 9: Euclidean norms of the linear (m/s) and angular (rad/s) velocities of both
    hands from the plant's poses (50 ms moving average), one column per case; the joint
    grasp marked."""
    fig, (top, bottom) = _panels(len(results), rows=2, height=3.2)
    for k, r in enumerate(results):
        t = np.asarray(r.logs["t"])
        for key, colour, label in (("giver_pose", GIVER_COLOUR, "giver"),
                                   ("receiver_pose", RECEIVER_COLOUR, "receiver")):
            lin, ang = hand_speeds(t, r.logs[key])
            top[k].plot(t, smoothed(lin, t), color=colour, label=label)
            bottom[k].plot(t, smoothed(ang, t), color=colour, label=label)
        for ax in (top[k], bottom[k]):
            tj = r.events.get("joint_grasp", math.nan)
            if math.isfinite(tj):
                ax.axvline(tj, color="tab:orange", ls=":", lw=1, label="joint grasp")
            ax.set_xlabel("t [s]")
        top[k].set_title(_case_title(r), fontsize=10)
        top[k].set_ylabel("‖v‖ [m/s]")
        bottom[k].set_ylabel("‖ω‖ [rad/s]")
    top[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_case_wrist_forces(results):
    """Fig. 10: the force each wrist senses along gravity (N, gripper weight subtracted,
    positive while it carries the object) during the load transfer, one panel per case,
    with the joint grasp and the giver's release marked."""
    fig, (axes,) = _panels(len(results), height=3.4)
    for ax, r in zip(axes, results, strict=True):
        t = np.asarray(r.logs["t"])
        ax.plot(t, r.logs["giver_load"], color=GIVER_COLOUR, label="giver wrist")
        ax.plot(t, r.logs["receiver_load"], color=RECEIVER_COLOUR, label="receiver wrist")
        for name, style, colour in (("joint_grasp", ":", "tab:orange"),
                                    ("release", "--", "tab:red")):
            te = r.events.get(name, math.nan)
            if math.isfinite(te):
                ax.axvline(te, color=colour, ls=style, lw=1, label=name.replace("_", " "))
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("force along gravity [N]")
        ax.set_title(_case_title(r), fontsize=10)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def three_case_figures(results) -> dict:
    """The paper's Fig. 7-10 for Table 2's three cases (``results`` in case order)."""
    return {"fig7_paths_frames": plot_case_paths_with_frames(results),
            "fig8_paths": plot_case_paths(results),
            "fig9_speeds": plot_case_speeds(results),
            "fig10_wrist_forces": plot_case_wrist_forces(results)}

