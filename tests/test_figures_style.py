"""Every figure of the package in the one style: 200 dpi PNG plus SVG, one colour per role,
legends outside the data, every marker explained, equal 3-D scale, nothing cropped.

The figures are drawn from real inputs: the shipped model's rollouts on the synthetic
demonstrations, the mirroring test on synthetic repetitions, and one real simulated
handover (moving target, 2.5 s: through the joint grasp and the release).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.markers import MarkerStyle
from mpl_toolkits.mplot3d import Axes3D
from PIL import Image

from handover_drake.evaluation import figures as fg
from handover_drake.evaluation import style
from handover_drake.evaluation.style import ROLE_COLOURS

# --- what "in the style" means, checked on a drawn figure -----------------------------------


def _draw(fig):
    FigureCanvasAgg(fig).draw()
    return fig.canvas.get_renderer()


def _legends(fig):
    out = list(fig.legends)
    out += [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    return out


def _data_boxes(fig, renderer):
    """Window extents of the data areas (the axes' patches, not their tick labels)."""
    return [ax.get_window_extent(renderer) for ax in fig.axes]


def assert_legends_outside_the_data(fig):
    renderer = _draw(fig)
    legends = _legends(fig)
    assert legends, "figure has no legend"
    for leg in legends:
        lb = leg.get_window_extent(renderer)
        for box in _data_boxes(fig, renderer):
            overlap_w = min(lb.x1, box.x1) - max(lb.x0, box.x0)
            overlap_h = min(lb.y1, box.y1) - max(lb.y0, box.y0)
            assert overlap_w <= 1 or overlap_h <= 1, "a legend covers an axis"


def _scatter_markers(ax) -> set[str]:
    found = set()
    for c in ax.collections:
        if not isinstance(c, PathCollection) or not c.get_paths():
            continue
        v = c.get_paths()[0].vertices
        for m in ("o", "x", "*", "^", "s", "v", "D", "+"):
            ms = MarkerStyle(m)
            ref = ms.get_path().transformed(ms.get_transform()).vertices
            if ref.shape == v.shape and np.allclose(ref, v):
                found.add(m)
    return found


def assert_every_marker_explained(fig):
    used = set().union(*(_scatter_markers(ax) for ax in fig.axes))
    explained = set()
    for leg in _legends(fig):
        for h in leg.legend_handles:
            marker = getattr(h, "get_marker", lambda: None)()
            if marker not in (None, "None", "", " "):
                explained.add(marker)
    assert used <= explained, f"markers {used - explained} have no legend entry"


def assert_equal_3d(fig):
    axes = [ax for ax in fig.axes if isinstance(ax, Axes3D)]
    assert axes
    for ax in axes:
        spans = np.array([np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())])
        box = np.asarray(ax.get_box_aspect(), float)
        metres_per_box_unit = spans / box
        assert metres_per_box_unit == pytest.approx([metres_per_box_unit[0]] * 3, rel=1e-6)


def _lines_by_label(fig) -> dict[str, list]:
    out: dict[str, list] = {}
    for ax in fig.axes:
        for line in ax.get_lines():
            out.setdefault(line.get_label(), []).append(line)
    return out


def check_style(fig, three_d: bool):
    assert_legends_outside_the_data(fig)
    assert_every_marker_explained(fig)
    if three_d:
        assert_equal_3d(fig)


# --- the style module -----------------------------------------------------------------------


def test_save_figure_writes_a_200_dpi_png_and_an_svg(tmp_path):
    fig = style.new_figure(4.0, 3.0)
    ax = fig.add_subplot(111)
    ax.plot([0, 1], [0, 1], label="giver", color=ROLE_COLOURS["giver"])
    style.legend_outside(ax)
    png, svg = style.save_figure(fig, tmp_path / "f.png")
    assert (png.name, svg.name) == ("f.png", "f.svg")
    with Image.open(png) as im:
        assert im.info["dpi"] == pytest.approx((200, 200), abs=0.5)
        # 4 x 3 in at 200 dpi, plus the legend right of the axes (kept, not cropped)
        assert im.size[0] > 4.0 * 200 and im.size[1] >= 2.5 * 200
    root = ET.parse(svg).getroot()
    assert root.tag.endswith("svg")
    assert "giver" in svg.read_text()
    assert not list(tmp_path.glob(".*tmp*"))  # written atomically, nothing left over


def test_role_colours_are_distinct_and_not_reused_for_events_or_frames():
    roles = set(ROLE_COLOURS.values())
    assert len(roles) == 4
    assert not roles & {c for _, c, _ in style.EVENT_STYLES.values()}
    assert not roles & set(style.FRAME_COLOURS)
    assert not roles & set(fg.SET_COLOURS)
    assert style.METHOD_COLOURS[0] == ROLE_COLOURS["giver"]  # the stable DS is the giver


def test_report_page_shows_the_role_key():
    html = style.role_key_html()
    for role, colour in ROLE_COLOURS.items():
        assert role in html and colour in html


# --- the evaluation figures -----------------------------------------------------------------


@pytest.fixture(scope="module")
def evaluation():
    from handover_drake.apps.experiments import evaluation_demonstrations, run_evaluation
    from handover_drake.ds import load_model
    from handover_drake.resources import default_model_path

    train, test, source = evaluation_demonstrations(seed=0)
    return run_evaluation(load_model(default_model_path()), train[:6], test, source=source)


@pytest.mark.parametrize("name", ["paths_train", "paths_test", "figure5"])
def test_target_frame_paths_are_in_the_style(evaluation, name):
    fig = evaluation["_figures"][name]
    check_style(fig, three_d=True)
    labels = _lines_by_label(fig)
    ds = labels.get("DS rollout") or labels["DS, mirroring on"]
    assert all(line.get_color() == ROLE_COLOURS["giver"] for line in ds)
    assert "target (origin of the target frame)" in [
        t.get_text() for leg in _legends(fig) for t in leg.get_texts()]


def test_orientation_frames_are_explained(evaluation):
    fig = evaluation["_figures"]["paths_train"]
    texts = [t.get_text() for leg in _legends(fig) for t in leg.get_texts()]
    assert set(style.FRAME_LABELS) <= set(texts)


def test_metric_bars_keep_their_legend_off_the_bars(evaluation):
    fig = evaluation["_figures"]["table1"]
    check_style(fig, three_d=False)
    methods = fg.plot_metric_bars({"stable DS (SEDS)": {"M1": 0.2, "M2": 0.24, "M3": 0.18},
                                   "unconstrained GMR": {"M1": 0.21, "M2": 0.2, "M3": 0.19},
                                   "linear DS (V = -xi)": {"M1": 0.2, "M2": 0.27, "M3": 0.21}})
    check_style(methods, three_d=False)
    bars = methods.axes[0].patches
    assert bars[0].get_facecolor()[:3] == pytest.approx(
        tuple(int(ROLE_COLOURS["giver"][k:k + 2], 16) / 255 for k in (1, 3, 5)))
    top = max(b.get_height() for b in bars)
    assert methods.axes[0].get_ylim()[1] > top * 1.1  # room for the value labels


def test_admissible_region_has_its_legend_below_the_panels():
    from handover_drake.apps.experiments import run_mirroring_validation
    from handover_drake.evaluation.mirroring import synthetic_mirroring_demonstrations

    A, B = synthetic_mirroring_demonstrations(5, obey=True, seed=0)
    fig = run_mirroring_validation(A, B, source="SYNTHETIC")["_figures"]["admissible_region"]
    check_style(fig, three_d=False)


def test_moving_target_paths_draw_the_ds_target():
    t = np.linspace(0, 1, 40)[:, None]
    taker = np.hstack([0.3 - 0.1 * t, 0.05 * t, -0.2 + 0.15 * t])
    offset = np.array([-0.3, -0.1, 0.0])
    giver = np.hstack([-0.3 + 0.25 * t, -0.2 + 0.1 * t, 0.1 * t])
    case = {"label": "a handover", "taker": taker, "target": taker + offset, "giver": giver,
            "methods": {"stable DS (SEDS)": giver + 0.01, "linear DS (V = -xi)": giver - 0.01}}
    fig = fg.plot_moving_target_cases([case, case])
    check_style(fig, three_d=True)
    target = _lines_by_label(fig)["DS target: taker's hand + offset"]
    assert len(target) == 2 and all(line.get_color() == ROLE_COLOURS["target"] for line in target)
    xs, ys, zs = target[0].get_data_3d()
    assert [xs[-1], ys[-1], zs[-1]] == pytest.approx(taker[-1] + offset)
    assert all(line.get_color() == ROLE_COLOURS["receiver"]
               for line in _lines_by_label(fig)["taker's hand (recorded)"])


# --- the figures of one simulated handover --------------------------------------------------


@pytest.fixture(scope="module")
def handover():
    from handover_drake.scenario.simulate import simulate

    result = simulate("moving", duration=2.5)
    assert np.isfinite(result.events["joint_grasp"]) and np.isfinite(result.events["release"])
    return result


def test_simulation_figures_are_written_as_png_and_svg(handover, tmp_path):
    from handover_drake.scenario.plots import write_plots

    files = write_plots(handover, tmp_path)
    assert set(files) == {"paths", "paths_svg", "velocities", "velocities_svg", "wrist_forces",
                          "wrist_forces_svg"}
    for name, path in files.items():
        if name.endswith("_svg"):
            assert ET.parse(path).getroot().tag.endswith("svg")
        else:
            with Image.open(path) as im:
                assert im.info["dpi"] == pytest.approx((200, 200), abs=0.5)
                assert im.size[0] >= 1200


def _figure_of(monkeypatch, fn, result, tmp_path):
    from handover_drake.scenario import plots

    drawn = []
    real_save = plots.style.save_figure
    monkeypatch.setattr(plots.style, "save_figure",
                        lambda fig, path: drawn.append(fig) or real_save(fig, path))
    fn(result, tmp_path / "f.png")
    return drawn[0]


def test_paths_figure_draws_the_target_and_the_exchange(handover, tmp_path, monkeypatch):
    from handover_drake.scenario import plots

    fig = _figure_of(monkeypatch, plots.plot_paths, handover, tmp_path)
    check_style(fig, three_d=True)
    lines = _lines_by_label(fig)
    assert lines["giver's hand (robot)"][0].get_color() == ROLE_COLOURS["giver"]
    assert lines["receiver's hand"][0].get_color() == ROLE_COLOURS["receiver"]
    target = lines["giver's DS target (receiver's hand + offset)"][0]
    assert target.get_color() == ROLE_COLOURS["target"]
    # the target the giver's DS converged to is where the hands met
    xs, ys, zs = target.get_data_3d()
    assert np.linalg.norm([xs[-1], ys[-1], zs[-1]] - handover.exchange_pose[:3]) < 0.03
    assert {"*", "x", "o"} <= _scatter_markers(fig.axes[0])


@pytest.mark.parametrize("fn", ["plot_velocities", "plot_wrist_forces"])
def test_time_plots_show_the_whole_run_with_every_event_explained(handover, tmp_path,
                                                                  monkeypatch, fn):
    from handover_drake.scenario import plots

    fig = _figure_of(monkeypatch, getattr(plots, fn), handover, tmp_path)
    check_style(fig, three_d=False)
    t = handover.logs["t"]
    texts = [t_.get_text() for leg in _legends(fig) for t_ in leg.get_texts()]
    for ax in fig.axes:
        assert ax.get_xlim() == pytest.approx((0.0, t[-1]))  # no cropped time axis
    for name, (label, _, _) in style.EVENT_STYLES.items():
        if np.isfinite(handover.events.get(name, np.nan)):
            assert label in texts


def test_simulation_cases_side_by_side_are_in_the_style(handover):
    fig = fg.plot_simulation_cases([handover, handover])
    check_style(fig, three_d=True)
    lines = _lines_by_label(fig)
    for label, role in (("giver's hand", "giver"), ("receiver's hand", "receiver"),
                        ("object", "object")):
        assert {line.get_color() for line in lines[label]} == {ROLE_COLOURS[role]}


def test_a_3d_box_fits_its_data_on_every_axis():
    """Equal scale, and the box as long as the data on each axis (a path 0.6 m long and
    0.02 m high gets a flat box, not a cube it fills a sliver of)."""
    fig = style.new_figure()
    ax = style.axes_3d(fig)
    x = np.linspace(0.0, 0.6, 50)
    pts = np.stack([x, 0.1 * x, 0.8 + 0.02 * np.sin(9 * x)], axis=1)
    style.set_equal_3d(ax, pts, margin=0.08, min_aspect=0.3)
    spans = np.array([np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())])
    assert spans[0] == pytest.approx(0.6 * 1.08, rel=1e-9)  # x: the data and the margin
    assert spans[2] == pytest.approx(0.3 * 0.6 * 1.08, rel=1e-9)  # z: clamped flat
    box = np.asarray(ax.get_box_aspect(), float)
    assert box / box.max() == pytest.approx(spans / spans.max(), rel=1e-9)


def test_every_event_a_simulation_reports_has_a_line_and_a_legend_entry(handover):
    fig = style.new_figure()
    ax = fig.add_subplot(111)
    style.mark_events(ax, {name: 1.0 for name in handover.events})
    labels = {line.get_label() for line in ax.get_lines()}
    assert set(handover.events) <= set(style.EVENT_STYLES)
    assert labels == {style.EVENT_STYLES[name][0] for name in handover.events}
