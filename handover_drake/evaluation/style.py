"""The one figure style of the package: role colours, markers, 3-D aspect, legends, saving.

Every figure (``handover-drake simulate``, ``evaluate``, ``validate-mirroring``, ``report``)
and the report page draw each role in one colour:

- the **giver** (the robot's hand, or the recorded human giver it learns from): blue;
- the **receiver** (the taker's hand): green;
- the **object** handed over: orange;
- the **target** of the giver's DS (the receiver's hand plus the grasp offset, or the
  origin of the target frame) and the exchange site where the hands met: red.

Recorded human motion is drawn dashed, model output solid; comparisons between methods use
:data:`METHOD_COLOURS`, whose first entry is the giver's colour (the stable DS of this
package). Orientation frames use :data:`FRAME_COLOURS` (x̂, ŷ, ẑ), chosen apart from the
role colours, and every figure that draws them says so in its legend
(:func:`frame_legend_handles`). Every marker in a figure has a legend entry.

:func:`save_figure` writes a 200 dpi PNG and an SVG beside it (vector, for a paper);
legends are placed outside the data (:func:`legend_outside`), 3-D axes have equal scale on
x, y and z (:func:`set_equal_3d`) and nothing is cropped (``bbox_inches="tight"`` keeps
outside legends in the file).
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from handover_drake.fileio import atomic_path

#: One colour per role, in every figure and on the report page.
ROLE_COLOURS = {
    "giver": "#1f77b4",
    "receiver": "#2ca02c",
    "object": "#ff7f0e",
    "target": "#d62728",
}
GIVER_COLOUR = ROLE_COLOURS["giver"]
RECEIVER_COLOUR = ROLE_COLOURS["receiver"]
OBJECT_COLOUR = ROLE_COLOURS["object"]
TARGET_COLOUR = ROLE_COLOURS["target"]

#: Recorded human motion (demonstrations, recorded givers): dark grey, dashed; model output
#: of the same role is solid in the role colour.
HUMAN_COLOUR = "#404040"
HUMAN_LINESTYLE = (0, (4, 2))

#: Methods compared on one axis (stable DS first, in the giver's colour).
METHOD_COLOURS = ("#1f77b4", "#9467bd", "#8c564b", "#7f7f7f", "#bcbd22", "#17becf")

#: Orientation-frame axes x̂, ŷ, ẑ (apart from the role colours; explained in the legend).
FRAME_COLOURS = ("#e377c2", "#bcbd22", "#17becf")
FRAME_LABELS = ("hand frame x̂", "hand frame ŷ (up)", "hand frame ẑ (out of the palm)")

#: Markers: where a path starts, the target, the exchange site.
START_MARKER = dict(marker="o", s=36, facecolors="white", linewidths=1.6)
TARGET_MARKER = dict(marker="x", s=60, color=TARGET_COLOUR, linewidths=2.0)
EXCHANGE_MARKER = dict(marker="*", s=180, color=TARGET_COLOUR, edgecolors="black",
                       linewidths=0.6)

#: Event lines of a simulated handover: (label, colour, line style); none is a role colour.
EVENT_STYLES = {
    "receiver_close": ("receiver closes its fingers", "#7f7f7f", (0, (1, 1.5))),
    "receiver_grasp": ("receiver's grip confirmed", "#dbdb8d", (0, (1, 1))),
    "joint_grasp": ("joint grasp (both hold)", "#9467bd", (0, (5, 2))),
    "pull_start": ("receiver starts to pull", "#c7c7c7", (0, (4, 1, 1, 1))),
    "load_transfer": ("load transfer begins", "#c49c94", (0, (2, 1))),
    "zero_crossing": ("giver's load crosses zero", "#8c564b", (0, (3, 1, 1, 1))),
    "release": ("giver releases", "#000000", "-"),
    "retract": ("giver retreats", "#17becf", (0, (6, 2, 1, 2))),
    "regrip": ("giver grips again (the load came back)", "#e377c2", (0, (2, 2))),
    "timeout": ("giver times out (keeps the object)", "#bcbd22", (0, (8, 2))),
    "missed": ("receiver misses the object", "#7f7f7f", (0, (1, 3))),
}

#: PNG resolution of every saved figure (dots per inch).
PNG_DPI = 200
FONT_SIZE = 9.0


def new_figure(width: float = 6.4, height: float = 4.6) -> Figure:
    """A :class:`~matplotlib.figure.Figure` in the package's style (no pyplot, no display)."""
    fig = Figure(figsize=(width, height))
    fig.set_layout_engine(None)
    return fig


def style_axes(ax, grid: bool = True) -> None:
    """Font sizes and a light grid for a 2-D axis."""
    ax.tick_params(labelsize=FONT_SIZE - 1)
    ax.xaxis.label.set_size(FONT_SIZE)
    ax.yaxis.label.set_size(FONT_SIZE)
    ax.title.set_size(FONT_SIZE + 1)
    if grid:
        ax.grid(alpha=0.3, lw=0.6)


def axes_3d(fig: Figure, pos=111, title: str = "", units: str = "m",
            labels: Sequence[str] = ("x", "y", "z")):
    """A 3-D axis with labelled axes (``units`` in brackets) and readable ticks."""
    args = tuple(pos) if isinstance(pos, tuple | list) else (pos,)
    ax = fig.add_subplot(*args, projection="3d")
    for setter, name in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), labels,
                            strict=True):
        setter(f"{name} [{units}]", fontsize=FONT_SIZE, labelpad=6)
    ax.tick_params(labelsize=FONT_SIZE - 2, pad=1)
    if title:
        ax.set_title(title, fontsize=FONT_SIZE + 1)
    return ax


def set_equal_3d(ax, points, margin: float = 0.08, min_half_range: float = 0.05,
                 min_aspect: float = 0.3) -> None:
    """Equal scale on x, y and z around ``points`` ((N, 3), any number of arrays stacked):
    each axis spans its own data with ``margin`` of the half range on every side (at
    least ``min_aspect`` of the largest span, so a flat path keeps some depth), and the
    box's sides are in the ratio of those spans, so the data fill the box and a metre is
    as long on every axis."""
    P = np.asarray(points, float).reshape(-1, 3)
    P = P[np.all(np.isfinite(P), axis=1)]
    if len(P) == 0:
        return
    lo, hi = P.min(axis=0), P.max(axis=0)
    c = (lo + hi) / 2
    largest = max(float(np.max(hi - lo)) / 2, min_half_range)
    r = np.maximum((hi - lo) / 2, min_aspect * largest) * (1 + margin)
    ax.set_xlim(c[0] - r[0], c[0] + r[0])
    ax.set_ylim(c[1] - r[1], c[1] + r[1])
    ax.set_zlim(c[2] - r[2], c[2] + r[2])
    ax.set_box_aspect(tuple(r / r.max()), zoom=1.1)
    # four ticks per axis at most, so labels of neighbouring ticks never collide
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))


def legend_outside(target, handles=None, labels=None, *, where: str = "right",
                   ncol: int = 1, title: str | None = None):
    """A legend outside the data: right of an axis (``where="right"``) or below a figure
    (``where="below"``). ``target`` is an axis or, for ``"below"``, a figure."""
    kw = dict(fontsize=FONT_SIZE - 1, frameon=False, title=title)
    if title:
        kw["title_fontsize"] = FONT_SIZE - 1
    if handles is None:
        handles, labels = target.get_legend_handles_labels()
    if where == "right":
        return target.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                             borderaxespad=0.0, ncol=ncol, **kw)
    if where == "below":
        return target.legend(handles, labels, loc="upper center",
                             bbox_to_anchor=(0.5, 0.0), ncol=ncol, **kw)
    raise ValueError(f"where must be 'right' or 'below'; got {where!r}")


def unique_legend_entries(axes: Iterable) -> tuple[list, list]:
    """Handles and labels of several axes, each label once (first occurrence wins)."""
    seen, handles, labels = set(), [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab and not lab.startswith("_") and lab not in seen:
                seen.add(lab)
                handles.append(h)
                labels.append(lab)
    return handles, labels


def frame_legend_handles() -> list[Line2D]:
    """Legend entries explaining the orientation-frame colours."""
    return [Line2D([], [], color=c, lw=1.6, label=lab)
            for c, lab in zip(FRAME_COLOURS, FRAME_LABELS, strict=True)]


def draw_frames(ax, p, R, length: float, lw: float = 1.0) -> None:
    """Orientation frames at positions ``p`` (N, 3) with rotation matrices ``R`` (N, 3, 3):
    one segment per axis in :data:`FRAME_COLOURS`."""
    p = np.asarray(p, float)
    R = np.asarray(R, float)
    for axis, colour in enumerate(FRAME_COLOURS):
        d = R[:, :, axis] * length
        ax.quiver(p[:, 0], p[:, 1], p[:, 2], d[:, 0], d[:, 1], d[:, 2], color=colour,
                  linewidth=lw, arrow_length_ratio=0.0)


def mark_events(ax, events, *, label: bool = True) -> None:
    """Vertical lines at the finite event times of ``events`` (seconds), in
    :data:`EVENT_STYLES`; with ``label`` each gets a legend entry."""
    for name, (text, colour, ls) in EVENT_STYLES.items():
        t = events.get(name)
        if t is not None and math.isfinite(t):
            ax.axvline(t, color=colour, ls=ls, lw=1.1, label=text if label else None)


def save_figure(fig: Figure, path, *, dpi: int = PNG_DPI, formats=("png", "svg")) -> list[Path]:
    """Write ``fig`` as ``path`` with each of ``formats`` as suffix (a 200 dpi PNG and an SVG
    by default), each atomically; nothing is cropped (tight bounding box including
    legends outside the axes). Returns the paths written."""
    base = Path(path)
    stem = base.with_suffix("") if base.suffix.lower() in {".png", ".svg", ".pdf"} else base
    written = []
    for fmt in formats:
        target = stem.with_suffix(f".{fmt}")
        with atomic_path(target, suffix=f".{fmt}") as tmp:
            fig.savefig(tmp, format=fmt, dpi=dpi, bbox_inches="tight", pad_inches=0.08)
        written.append(target)
    return written


def figure_to_base64(fig: Figure, fmt: str = "png", dpi: int = PNG_DPI) -> str:
    """The figure as a base64 string, for ``<img src="data:image/png;base64,...">``."""
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi, bbox_inches="tight", pad_inches=0.08)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def role_key_html() -> str:
    """A one-line colour key of the roles, for an HTML page."""
    items = "".join(
        f'<span class=role><span class=swatch style="background:{c}"></span>{r}</span>'
        for r, c in ROLE_COLOURS.items()
    )
    return f'<p class=rolekey>Colours in every figure: {items}</p>'
