"""The comparison's one table, from its summary (:func:`handover_drake.apps.compare
.build_summary`): a row per figure, a column per policy, as Markdown (``table.md``) and CSV
(``table.csv``, the same cells).

A figure's cell is its median over the scenes where the run has it, ``[n k]`` when that is
fewer than the scenes, and for a policy other than the reference the two-sided Wilcoxon
signed-rank test against it over the paired scenes, ``(p …)``. Rates are ``k of n`` with
their 95 % Wilson interval; the McNemar rows give the exact test's p of the paired outcomes.
The last row says, for each scene a policy did not hand over in, why (the verdict's
reason).
"""

from __future__ import annotations

import csv
import io
import math

from handover_drake.fileio import write_text

#: The figure rows: (label, run_metrics key, decimals).
FIGURE_ROWS = (
    ("time to joint grasp (s)", "time_to_joint_grasp", 2),
    ("giver path length (m)", "path_length", 3),
    ("giver peak speed (m/s)", "peak_speed", 3),
    ("giver speed peaks", "n_peaks", 1),
    ("jerk ∫‖d³p/dt³‖² dt (m²/s⁵)", "integrated_squared_jerk", 1),
    ("dimensionless jerk", "dimensionless_jerk", 0),
    ("path vs the recorded human giver, DTW (cm)", "dtw_to_human_cm", 1),
    ("transfer time (s)", "transfer_time", 3),
    ("giver overshoot (N)", "overshoot", 3),
)
#: The label of the last row: the scenes not handed over in, and why.
FAILURES_ROW = "not handed over (scene: why)"


def format_p(test: dict | None) -> str:
    """A paired test's p value for a cell: ``p 0.031``; ``no pairs`` or ``no difference``
    when there is nothing to test."""
    if not test:
        return "no pairs"
    if test.get("n_pairs", 0) == 0:
        return "no pairs"
    p = test.get("p_value")
    if p is None:
        return "no difference"
    return f"p {p:.2g}" if p < 0.01 else f"p {p:.3f}"


def format_rate(rate: dict | None) -> str:
    """``k of n (95 % CI lo–hi %)`` of a :func:`~handover_drake.evaluation.statistics
    .rate_with_interval` dict."""
    if not rate or not rate.get("of"):
        return "–"
    low, high = rate["ci95"]
    return (f"{rate['count']} of {rate['of']} (95 % CI {100 * low:.0f}–{100 * high:.0f} %)")


def format_median(entry: dict, key: str, decimals: int, runs: int) -> str:
    """The median of figure ``key`` in a policy's scene entry, ``[n k]`` when fewer than
    ``runs`` runs have it, ``–`` when none does."""
    figure = entry["scenes"]["figures"][key]
    if figure["median"] is None or not math.isfinite(figure["median"]):
        return "–"
    text = f"{figure['median']:.{decimals}f}"
    if figure["n"] < runs:
        text += f" [n {figure['n']}]"
    return text


def table_rows(summary: dict) -> list[list[str]]:
    """The table: a header row (``figure`` and the policies), then a row per figure."""
    policies = summary["settings"]["policies"]
    reference = summary["reference"]
    entries = summary["policies"]
    against = "against_" + reference
    rows = [["figure", *policies],
            ["scenes handed over",
             *(format_rate(entries[p]["scenes"]["handover_rate"]) for p in policies)]]
    for label, key, decimals in FIGURE_ROWS:
        cells = []
        for p in policies:
            e = entries[p]
            text = format_median(e, key, decimals, e["scenes"]["runs"])
            if p != reference and text != "–":
                text += f" ({format_p(e['scenes'][against][key])})"
            cells.append(text)
        rows.append([label, *cells])
    rows.append([f"handed over vs {reference}, paired scenes (McNemar)",
                 *("reference" if p == reference else format_p(entries[p]["scenes"][against]
                                                               ["outcome"]) for p in policies)])
    rows += _sweep_rows(summary, policies, reference)
    rows.append([FAILURES_ROW, *(_failures(entries[p]["failures"]) for p in policies)])
    return rows


def _sweep_rows(summary: dict, policies, reference: str) -> list[list[str]]:
    entries = summary["policies"]
    if not all(entries[p].get("sweep") for p in policies):
        return []
    sweep = {p: entries[p]["sweep"] for p in policies}
    against = "against_" + reference
    return [
        ["sweep: handed over, receiver cooperating",
         *(format_rate(sweep[p]["handover_rate"]) for p in policies)],
        ["sweep: handed over, all episodes",
         *(format_rate(sweep[p]["handover_rate_all"]) for p in policies)],
        ["sweep: giver drops / early releases / errors",
         *(f"{sweep[p]['giver_drops']} / {sweep[p]['released_early']} / {sweep[p]['errors']}"
           for p in policies)],
        [f"sweep: handed over vs {reference} (McNemar, receiver cooperating)",
         *("reference" if p == reference else format_p(sweep[p][against]["outcome"])
           for p in policies)],
        [f"sweep: time to joint grasp vs {reference} (Wilcoxon)",
         *("reference" if p == reference else
           _difference(sweep[p][against]["time_to_joint_grasp"]) for p in policies)],
    ]


def _difference(test: dict) -> str:
    if test.get("median_difference") is None:
        return format_p(test)
    return f"median Δ {test['median_difference']:+.2f} s ({format_p(test)})"


def _failures(failures: list[dict]) -> str:
    return "; ".join(f"{f['scene']}: {f['reason']}" for f in failures) or "none"


def table_markdown(summary: dict) -> str:
    """``table.md``: what was compared, the table, what its cells mean."""
    rows = table_rows(summary)
    s = summary["settings"]
    sweep = s["sweep"]
    lines = [
        "# Giver policies compared",
        "",
        f"Scenes ({len(s['scenes'])}): {', '.join(s['scenes'])}. Fault sweep: "
        f"{sweep['episodes']} episodes of `{sweep['scenario']}` per policy (seed "
        f"{sweep['seed']}, the same draws for every policy).",
        "",
        "| " + " | ".join(_cell(c) for c in rows[0]) + " |",
        "|" + "---|" * len(rows[0]),
    ]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows[1:]]
    lines += [
        "",
        f"A figure is the median over the scenes where the run has it ([n k]: only k of "
        f"them); (p …): the two-sided Wilcoxon signed-rank test against "
        f"{summary['reference']} over the scenes both have it; McNemar: the exact test of "
        "the paired outcomes (handed over or not); rates: k of n with the 95 % Wilson "
        "interval.",
        "",
    ]
    return "\n".join(lines)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|")


def table_csv(summary: dict) -> str:
    """``table.csv``: the same rows and cells."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(table_rows(summary))
    return buffer.getvalue()


def write_table(summary: dict, markdown_path, csv_path) -> None:
    """Write ``table.md`` and ``table.csv`` (each atomically)."""
    write_text(markdown_path, table_markdown(summary))
    write_text(csv_path, table_csv(summary))
