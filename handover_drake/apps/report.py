"""``handover-drake report``: one self-contained HTML page with every evaluation.

Sections: Table 1 and Fig. 5 of the default (or a given) model on its SYNTHETIC
train/test demonstrations; the section 3.2 mirroring test on SYNTHETIC repetitions
that obey and that violate mirroring; the moving-target test on the real STL KTH
handovers (when their folder is given or found); the simulated handover cases and the
diagram (unless ``--no-simulation``). Every figure is embedded as
base64 PNG (the diagram as inline SVG), so the page needs no other file. The page ends
with the exact commands and package versions that made it. A skipped section says why.
"""

from __future__ import annotations

import base64
import html
import importlib.metadata
import math
import platform
import re
import sys
import time
import traceback
from pathlib import Path

import numpy as np
from tqdm import tqdm

from handover_drake.apps.experiments import (
    evaluation_demonstrations,
    moving_target_splits,
    run_evaluation,
    run_mirroring_validation,
    run_moving_target,
    run_simulation_cases,
)
from handover_drake.ds import load_model
from handover_drake.errors import HandoverError
from handover_drake.evaluation.mirroring import synthetic_mirroring_demonstrations
from handover_drake.evaluation.style import PNG_DPI, figure_to_base64, role_key_html
from handover_drake.fileio import write_json, write_text
from handover_drake.resources import default_model_path, repository_data_path
from handover_drake.scenario import preset_names
from handover_drake.scenario.builder import build_handover
from handover_drake.scenario.graphviz import diagram_to_svg

#: The paper's Table 1, for comparison on the page.
PAPER_TABLE1 = {"train": {"M1": 0.0177, "M2": 0.1708, "M3": 0.1523},
                "test": {"M1": 0.0159, "M2": 0.199, "M3": 0.206}}

_PACKAGES = ("handover_drake", "drake", "numpy", "scipy", "scikit-learn", "matplotlib",
             "dtw-python", "pydot")


def find_kth_data() -> Path | None:
    """The STL KTH handovers shipped in the repository's ``data/stl_kth_handovers``, if there."""
    folder = repository_data_path("stl_kth_handovers")
    return folder if (folder / "learning_data").is_dir() else None


def versions() -> dict:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for p in _PACKAGES:
        try:
            out[p] = importlib.metadata.version(p)
        except importlib.metadata.PackageNotFoundError:
            out[p] = "not installed"
    return out


# ---------------------------------------------------------------------------
# HTML helpers
# ---------------------------------------------------------------------------


def _esc(x) -> str:
    return html.escape(str(x))


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return _esc(v)
    if isinstance(v, float | np.floating):
        return "–" if not math.isfinite(v) else f"{v:.4f}"
    return _esc(v)


def _heading(c) -> str:
    """A column heading that can wrap: snake_case names are shown with spaces."""
    return _esc(str(c).replace("_", " "))


def _table(rows: dict, columns, *, first: str = "") -> str:
    head = "".join(f"<th>{_heading(c)}</th>" for c in [first, *columns])
    body = ""
    for name, row in rows.items():
        cells = "".join(f"<td>{_fmt(row.get(c))}</td>" for c in columns)
        body += f"<tr><th>{_esc(name)}</th>{cells}</tr>"
    return f"<div class=tablebox><table><tr>{head}</tr>{body}</table></div>"


def _img(fig, alt: str, wide: bool = False) -> str:
    """A figure as an embedded PNG (the package's figure style, 200 dpi), shown at most as
    wide as the page; ``wide`` figures take the full width."""
    data = figure_to_base64(fig)
    png = base64.b64decode(data[:64])  # the IHDR chunk: width and height at bytes 16-24
    width = int.from_bytes(png[16:20], "big") * 100 // PNG_DPI  # shown at 100 px per inch
    cls = " class=wide" if wide else ""
    return (f'<figure{cls}><img alt="{_esc(alt)}" width={width} src="data:image/png;base64,'
            f'{data}"><figcaption>{_esc(alt)}</figcaption></figure>')


def _cmd(text: str) -> str:
    return f"<pre><code>{_esc(text)}</code></pre>"


_CSS = """
*{box-sizing:border-box}
body{font-family:system-ui,sans-serif;max-width:1120px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
.tablebox{max-width:100%;overflow-x:auto}
table{border-collapse:collapse;margin:.8em 0;font-size:.9em;max-width:100%}
td,th{border:1px solid #bbb;padding:.25em .5em;text-align:right}
th{background:#f3f3f3;overflow-wrap:break-word;min-width:4em}
figure{display:inline-block;margin:.5em;vertical-align:top;max-width:calc(100% - 1em)}
figure.wide{display:block;max-width:100%}
img{max-width:100%;height:auto}figcaption{font-size:.85em;color:#555}
pre{background:#f6f6f6;padding:.6em;overflow-x:auto;white-space:pre-wrap}
.skip{background:#fff3cd;padding:.6em;border-left:4px solid #e0a800}
.note{color:#555;font-size:.92em}
.rolekey .role{margin:0 .8em 0 .3em;white-space:nowrap}
.rolekey .swatch{display:inline-block;width:1.6em;height:.7em;margin-right:.3em;
vertical-align:middle;border-radius:2px}
.zoom{border:1px solid #ccc;position:relative;background:#fff}
.zoom svg{display:block;width:100%;height:auto;min-height:240px;max-height:85vh;cursor:grab;
touch-action:none}
.zoom .tools{position:absolute;top:.4em;right:.4em;display:flex;gap:.3em}
.zoom button{font:inherit;padding:.1em .6em;background:#f3f3f3;border:1px solid #999;
border-radius:3px;cursor:pointer}
"""

#: Pan (drag) and zoom (wheel, buttons) of an inline SVG in a ``.zoom`` box, by changing
#: its viewBox; plain JavaScript shipped in the page (no library, no network).
_ZOOM_JS = """
(function(){
document.querySelectorAll('.zoom').forEach(function(box){
  var svg=box.querySelector('svg'); if(!svg) return;
  var b=svg.viewBox.baseVal, home=[b.x,b.y,b.width,b.height], vb=home.slice(), drag=null;
  function apply(){svg.setAttribute('viewBox',vb.join(' '));}
  function zoom(f,cx,cy){var w=vb[2]*f,h=vb[3]*f;vb[0]+=(vb[2]-w)*cx;vb[1]+=(vb[3]-h)*cy;
    vb[2]=w;vb[3]=h;apply();}
  box.addEventListener('wheel',function(e){e.preventDefault();var r=svg.getBoundingClientRect();
    zoom(e.deltaY<0?0.8:1.25,(e.clientX-r.left)/r.width,(e.clientY-r.top)/r.height);},
    {passive:false});
  svg.addEventListener('pointerdown',function(e){drag=[e.clientX,e.clientY];
    svg.setPointerCapture(e.pointerId);});
  svg.addEventListener('pointermove',function(e){if(!drag)return;var r=svg.getBoundingClientRect();
    var s=Math.max(vb[2]/r.width,vb[3]/r.height);vb[0]-=(e.clientX-drag[0])*s;
    vb[1]-=(e.clientY-drag[1])*s;drag=[e.clientX,e.clientY];apply();});
  svg.addEventListener('pointerup',function(){drag=null;});
  box.querySelectorAll('button').forEach(function(btn){btn.addEventListener('click',function(){
    var a=btn.dataset.zoom; if(a==='in')zoom(0.7,0.5,0.5); else if(a==='out')zoom(1/0.7,0.5,0.5);
    else {vb=home.slice();apply();}});});
});
})();
"""


def _zoomable_svg(svg: str, caption: str) -> str:
    """An inline SVG shown whole (fitted to the page width) that the reader can zoom with the
    mouse wheel or the buttons and pan by dragging."""
    svg = svg[svg.index("<svg"):]
    head_end = svg.index(">")
    head = re.sub(r'\s(width|height)="[^"]*"', "", svg[:head_end])
    box = re.search(r'viewBox="([^"]*)"', head)
    w, h = ([float(v) for v in box.group(1).split()][2:] if box else (4.0, 3.0))
    # the box takes the diagram's own proportions at the page's width: the whole diagram
    svg = (head + f' preserveAspectRatio="xMidYMid meet" style="aspect-ratio:{w:.0f}/{h:.0f}"'
           + svg[head_end:])
    tools = ('<div class=tools><button type=button data-zoom=in title="zoom in">+</button>'
             '<button type=button data-zoom=out title="zoom out">−</button>'
             '<button type=button data-zoom=fit title="whole diagram">fit</button></div>')
    return (f"<figure class=wide><div class=zoom>{tools}{svg}</div>"
            f"<figcaption>{_esc(caption)}</figcaption></figure>")


# ---------------------------------------------------------------------------
# Sections
# ---------------------------------------------------------------------------


def _section_table1(model, model_label: str, seed: int, cmds: list) -> tuple[str, dict]:
    train, test, source = evaluation_demonstrations(seed=seed)
    summary = run_evaluation(model, train, test, source=source)
    figs = summary.pop("_figures")
    cols = ["M1", "M2", "M3", "n_trajectories", "n_samples", "mean_aligned_position_gap_m"]
    rows = dict(summary["table1"])
    rows.update({f"paper, {k}": v for k, v in PAPER_TABLE1.items()})
    parts = [
        "<h2>Table 1: accuracy of the learned pose DS (eq. 19-20)</h2>",
        f"<p>Model: {_esc(model_label)}. Demonstrations: {_esc(source)} — generated, not "
        "recorded (no real 6-D fixed-target handover set is available). Each rollout starts "
        "at the demonstration's initial pose, runs toward its fixed target for up to twice "
        "its duration and stops once as close to the target as the human ended; both are "
        "DTW-aligned with the local distance d_n + d_o (eq. 17-18).</p>",
        _table(rows, cols, first="set"),
        "<p class=note>M2 uses d_c = 1 − cos exactly as written, so it can reach 2 for "
        "opposite velocities (the paper states [0, 1]); zero velocities (≤ 1 mm/s, "
        "1 mrad/s) count as rest: d_c(0,0) = 0, d_c(0,u) = 1.</p>",
        _img(figs["table1"], "M1-M3 on the training and test sets"),
        _img(figs["paths_train"], "Fig. 4a analogue: training-set paths"),
        _img(figs["paths_test"], "Fig. 4b analogue: test-set paths (x̂ > 0 via mirroring)"),
    ]
    if summary.get("figure5"):
        parts += [
            "<h2>Figure 5: the untrained half-space, mirroring off vs on</h2>",
            f"<p>The {summary['figure5']['mirroring_on']['n_trajectories']} test demonstrations "
            "that start at x̂ > 0 of the target frame, rolled out without and with Algorithm "
            "1's mirroring.</p>",
            _table(summary["figure5"], cols, first="rollout"),
            _img(figs["figure5"], "Fig. 5 analogue"),
        ]
    cmds.append("handover-drake evaluate" + ("" if model_label.startswith("shipped")
                                             else f" --model {model_label}")
                + f" --seed {seed} --out out/evaluate")
    return "\n".join(parts), summary


def _section_mirroring(seed: int, cmds: list) -> tuple[str, dict]:
    out, parts = {}, [
        "<h2>Section 3.2: the mirroring hypothesis test</h2>",
        "<p>SYNTHETIC repeated demonstrations (10 from a pose P, 10 from its mirror P_m, with "
        "start errors of about 2 cm, timing variability and 2 mm noise): one set obeys "
        "mirroring by construction, the other starts from P_m but bows and turns the wrist "
        "the same way as from P. The paper's own recordings are not available. Region = "
        "mean ± std of the 45 within-P distance trajectories (positions: Euclidean, m; "
        "orientations: 1 − |Q₁ᵀQ₂|); red: the 100 distance trajectories {T_i, T̂_mj}.</p>",
    ]
    figs = []
    for mode in ("obey", "violate"):
        A, B = synthetic_mirroring_demonstrations(10, obey=mode == "obey", seed=seed)
        summary = run_mirroring_validation(A, B, source=f"SYNTHETIC, {mode}s mirroring")
        figs.append(summary.pop("_figures")["admissible_region"])
        summary.pop("_result")
        out[mode] = summary
        cmds.append(f"handover-drake validate-mirroring --synthetic {mode} --seed {seed} "
                    f"--out out/mirroring-{mode}")
    cols = ["inside_fraction", "within_inside_fraction", "relative_inside_fraction",
            "below_upper_fraction", "inside_fraction_position", "inside_fraction_orientation"]
    parts.append(_table(out, cols, first="data"))
    parts.append("<p class=note>Because the region is mean ± one std, even the within-P "
                 "distance trajectories are only partly inside it (within_inside_fraction); "
                 "the ratio to it is about 1 when mirroring holds.</p>")
    parts += [_img(fig, f"admissible region, data that {mode}s mirroring")
              for fig, mode in zip(figs, ("obey", "violate"), strict=True)]
    return "\n".join(parts), out


def _section_moving(kth_path, seed: int, max_test, cmds: list, n_splits: int = 3,
                    max_train=None) -> tuple[str, dict]:
    summary = run_moving_target(kth_path, seed=seed, max_test=max_test, max_train=max_train)
    figs = summary.pop("_figures")
    main_result = summary.pop("_result")

    def command(split_seed, out):
        return (f"handover-drake evaluate --experiment moving-target --data {kth_path} --seed "
                f"{split_seed}" + (f" --max-test {max_test}" if max_test else "") + f" --out {out}")

    cmds.append(command(seed, "out/moving-target"))
    info = summary["info"]
    cols = ["M1", "M2", "M3", "mean_aligned_position_gap_m", "mean_final_position_error_m",
            "n_trajectories"]
    parts = [
        "<h2>Moving targets on real people (STL KTH handovers)</h2>",
        f"<p>{info['n_handovers']} recorded human-human handovers (Khanna et al., RO-MAN 2023; "
        "preprocessing by Fredberg 2023; MIT licence), right-hand positions at 24 Hz, both "
        f"hands moving. Split by participant pair: {', '.join(info['train_pairs'])} train "
        f"({info['n_train']} handovers, {info['n_training_pairs']} pairs (ξ, v)), the other "
        f"pairs test ({info['n_test']} handovers). The giver's target is the taker's hand "
        f"plus the constant offset {np.round(info['target_offset_m'], 3).tolist()} m (mean "
        "final giver − taker position of the training handovers). Each model is rolled out "
        "from the recorded giver start toward the recorded taker hand (interpolated in "
        "time) for the recorded duration, and compared with the recorded giver path by the "
        f"position-only M1-M3 (K = {info['n_components']} Gaussians for both GMR models).</p>",
        _table(summary["methods"], cols, first="method"),
        "<p>Paired, per test handover (same handovers for every method): how often the "
        "stable DS is closer to the recorded giver path than each other method.</p>",
        _table(summary["paired_vs_stable_ds"], ["fraction_reference_gap_smaller",
                                                 "fraction_reference_M1_smaller",
                                                 "mean_gap_difference_m"], first="vs"),
        f"<p class=note>The stable learner is {_esc(info.get('stable_label', 'stable GMR'))} "
        f"(K, ε, metric and gating chosen by validation on held-out participant pairs: "
        f"ε = {info.get('epsilon', float('nan')):.3g} 1/s, {_esc(info.get('metric', '-'))} "
        f"metric, {_esc(info.get('gating', '-'))} gating). Stability margins (the largest "
        "rate λ with AᵀP + PA ⪯ 2λP over the components, P the model's Lyapunov metric; "
        "&lt; 0 certifies global stability): " + ", ".join(f"{_esc(k)}: {v:.3g}" for k, v in
                                   info["stability_margin"].items()) + ".</p>",
    ]
    if n_splits > 1:
        seeds = [seed + k for k in range(n_splits)]
        robustness = moving_target_splits(kth_path, seeds=seeds, first=main_result,
                                          max_test=max_test, max_train=max_train)
        summary["splits"] = robustness
        rows = {}
        for split in robustness["splits"]:
            row = {f"gap [m]: {k}": v for k, v in split["gap_m"].items()}
            row.update({f"closer than {k}": v for k, v in
                        split["paired_fraction_stable_ds_closer"].items()})
            rows[f"seed {split['seed']} (test: not {', '.join(split['train_pairs'])})"] = row
        parts += [
            f"<h3>Robustness over {n_splits} participant-pair splits</h3>",
            "<p>Mean aligned position gap per method, and the fraction of test handovers "
            "on which the stable DS is closer than each other method. The stable DS had the "
            f"smallest mean gap in {robustness['stable_ds_best_gap']} of {n_splits} splits.</p>",
            _table(rows, list(next(iter(rows.values()))), first="split"),
        ]
        cmds += [command(other, f"out/moving-target-seed{other}") for other in seeds[1:]]
    parts += [
        _img(figs["moving_target_metrics"], "moving-target comparison"),
        _img(figs["moving_target_paths"], "example test handovers (world frame)"),
    ]
    return "\n".join(parts), summary


def _section_simulation(model, max_cases: int, cmds: list, progress=None) -> tuple[str, dict]:
    summary = run_simulation_cases(model=model, max_cases=max_cases,
                                   on_case=progress and (lambda name: progress(1)))
    figs = summary.pop("_figures")
    cmds.append("handover-drake evaluate --experiment simulation --out out/simulation")
    cmds += [f"handover-drake simulate --scenario {n}" for n in summary["presets"]]
    cols = ["description", "target case", "receiver", "success", "release [s]",
            "simulated [s]", "wall [s]"]
    parts = ["<h2>Simulated handovers (Table 2 cases and variations)</h2>",
             "<p>Drake MultibodyPlant with two 7-DoF arms, grippers and the object; the "
             "giver's pose DS (the model above) drives differential IK, the wrist load "
             "along gravity decides the release (section 5).</p>",
             _table(summary["cases"], cols, first="scenario")]
    for name, fig in figs.items():
        parts.append(_img(fig, "paths, hand speeds and wrist loads side by side: "
                          + ", ".join(summary["figure_cases"].get(name, [name])), wide=True))
    first = next((c for c in summary["scenarios"] if c.name == "moving"),
                 summary["scenarios"][0])
    svg = _diagram_svg(first, model)
    parts.append(f"<h3>Diagram of '{_esc(first.name)}'</h3>")
    parts.append(_zoomable_svg(svg, "Drake diagram (depth 1, log sinks hidden; "
                               "`handover-drake diagram --with-loggers` draws them): scroll "
                               "to zoom, drag to pan, 'fit' for the whole diagram")
                 if svg.startswith("<") else
                 f"<p class=skip>Diagram SVG skipped: {_esc(svg)}</p>")
    summary.pop("scenarios")
    return "\n".join(parts), summary


def section_progress(name: str, steps: int) -> tqdm:
    """The progress bar of one report section on stderr: ``steps`` steps (the simulation
    section one per simulated case)."""
    return tqdm(total=steps, desc=f"report: {name}", unit="step", file=sys.stderr,
                dynamic_ncols=True)


def _diagram_svg(scenario, model) -> str:
    """Inline SVG of the handover diagram, or the reason it could not be made."""
    try:
        svg = diagram_to_svg(build_handover(scenario, model).diagram, max_depth=1)
        return svg[svg.index("<svg"):]
    except Exception as exc:  # the SVG is optional: Graphviz 'dot' may be missing
        return f"{type(exc).__name__}: {exc}"


# ---------------------------------------------------------------------------
# The page
# ---------------------------------------------------------------------------


def build_report(out, *, model_path=None, kth_path=None, seed: int = 0, max_test=None,
                 max_train=None, moving_splits: int = 3, simulation: bool = True,
                 max_simulation_cases: int = 8, argv=None) -> dict:
    """Run every evaluation and write ``out/index.html`` and ``out/summary.json``.

    ``model_path`` defaults to the shipped model; ``kth_path`` to the STL KTH handovers
    shipped in the repository's ``data/`` (:func:`find_kth_data`; the section is skipped,
    saying so, where that folder is absent, as in an installed wheel);
    ``simulation=False`` skips the simulated cases. Returns the summary (with the
    status of each section and the path of the page).
    """
    t0 = time.perf_counter()
    out = Path(out)
    path = Path(model_path) if model_path else default_model_path()
    if not path.is_file():
        raise HandoverError(f"model file {path} not found; pass --model PATH or train one with "
                            "`handover-drake train --preset default`")
    model = load_model(path)
    label = str(path) if model_path else f"shipped default model ({path.name})"
    cmds: list[str] = []
    sections: dict[str, str] = {}
    body: list[str] = []
    summary: dict = {"model": str(path), "seed": seed}

    def run(name, section, *arguments, steps: int = 1):
        """One section, with its progress bar on stderr: one step for the section, or
        ``steps`` of them that the section advances itself (``progress``, a callable)."""
        started = time.perf_counter()
        bar = section_progress(name, steps)
        try:
            if steps > 1:
                section_html, section_summary = section(*arguments, progress=bar.update)
            else:
                section_html, section_summary = section(*arguments)
                bar.update(1)
            body.append(section_html)
            summary[name] = section_summary
            sections[name] = f"ok ({time.perf_counter() - started:.1f} s)"
        except Exception as exc:
            if not isinstance(exc, HandoverError | ImportError | ModuleNotFoundError):
                detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
            else:
                detail = f"{type(exc).__name__}: {exc}"
            body.append(f"<h2>{_esc(name)}</h2><p class=skip>Skipped: {_esc(detail)}</p>")
            sections[name] = f"skipped: {detail}"
        finally:
            bar.close()

    run("table1", _section_table1, model, label, seed, cmds)
    run("mirroring", _section_mirroring, seed, cmds)
    kth = Path(kth_path) if kth_path else find_kth_data()
    if kth is None or not kth.exists():
        why = (f"{kth_path} does not exist" if kth_path else
               "the repository's data/stl_kth_handovers folder is not beside the installed "
               "package (pass --kth PATH)")
        body.append(f"<h2>Moving targets on real people</h2><p class=skip>Skipped: {_esc(why)}"
                    "</p>")
        sections["moving_target"] = f"skipped: {why}"
    else:
        run("moving_target", _section_moving, kth, seed, max_test, cmds, moving_splits,
            max_train)
    if simulation:
        run("simulation", _section_simulation, model, max_simulation_cases, cmds,
            steps=len(preset_names()[:max_simulation_cases]))
    else:
        body.append("<h2>Simulated handovers</h2><p class=skip>Skipped: --no-simulation was "
                    "given.</p>")
        sections["simulation"] = "skipped: --no-simulation"

    vers = versions()
    made = " ".join(argv) if argv else "build_report(...)"
    elapsed = time.perf_counter() - t0
    foot = [
        "<h2>How this page was made</h2>",
        f"<p>Generated {time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())} in "
        f"{elapsed:.0f} s by:</p>", _cmd(made),
        "<p>Each section alone:</p>", _cmd("\n".join(cmds)),
        _table({k: {"version": v} for k, v in vers.items()}, ["version"], first="package"),
    ]
    page = (
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>"
        "<title>handover_drake evaluation report</title>"
        f"<style>{_CSS}</style></head><body>"
        "<h1>handover_drake: evaluation report</h1>" + role_key_html() +
        "<p>Measurements after sections 3.2 and 4.2-4.3 of the paper, plus a moving-target "
        "test on recorded human handovers. Sections: "
        + ", ".join(f"{_esc(k)} — {_esc(v)}" for k, v in sections.items()) + ".</p>"
        + "\n".join(body) + "\n".join(foot) + f"<script>{_ZOOM_JS}</script></body></html>"
    )
    html_path = out / "index.html"
    write_text(html_path, page)
    summary.update(sections=sections, versions=vers, commands=cmds, command=made,
                   elapsed_s=round(elapsed, 1), html=str(html_path))
    write_json(out / "summary.json", summary)
    return summary
