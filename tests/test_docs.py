"""The documentation: it builds offline without a warning, its generated pages are current,
its numbers come from the results' JSON or the code, the README stays short, and the
summary.json reference describes every key a run writes."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from docs_numbers import is_in_json, json_numbers, numbers_on_page

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
RESULTS = DOCS / "results"
sys.path.insert(0, str(REPO / "tools"))

import docs_reference  # noqa: E402
import render_docs  # noqa: E402
import summary_keys  # noqa: E402

#: The pages rendered from the results' JSON, and the README: every number in the JSON.
MEASURED_PAGES = ("README.md", "docs/results.md", "docs/benchmarks.md")
#: The generated reference pages: numbers from the code (defaults, the example run, the
#: bad-input cases' messages), checked by being regenerated.
REFERENCE_PAGES = ("docs/reference/scenario-yaml.md", "docs/reference/summary-json.md",
                   "docs/reference/exit-codes.md", "docs/reference/bad-inputs.md")


def hand_written_pages() -> list[Path]:
    generated = {REPO / p for p in (*MEASURED_PAGES, *REFERENCE_PAGES)}
    return sorted(p for p in DOCS.rglob("*.md")
                  if p not in generated and "_build" not in p.parts)


# --- the build -----------------------------------------------------------------------------


def test_the_site_builds_offline_with_no_warning(tmp_path):
    """``sphinx-build -W`` (what ``make docs`` runs): no warning, no remote asset."""
    out = tmp_path / "html"
    run = subprocess.run(
        [str(Path(sys.executable).parent / "sphinx-build"), "-W", "--keep-going", "-q", "-b",
         "html", "-d", str(tmp_path / "doctrees"), str(DOCS), str(out)],
        capture_output=True, text=True, cwd=REPO, timeout=600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert "WARNING" not in run.stderr and "ERROR" not in run.stderr, run.stderr[-3000:]
    pages = list(out.rglob("*.html"))
    assert len(pages) >= 20
    remote = re.compile(r'<(?:script|link|img)[^>]+(?:src|href)="(?:https?:)?//', re.I)
    for page in pages:
        assert not remote.search(page.read_text()), f"{page} loads a remote asset"
    cli = (out / "reference" / "cli.html").read_text()
    assert "--dask-scheduler" in cli and "validate-mirroring" in cli  # from the parsers
    # Every role rendered to its value: no role left as text, none read as another role.
    left = re.compile(r"\{(?:result|default|value)\}|problematic|\|(?:num|pct|cm|mm|ms|hz|int)<")
    for page in pages:
        assert not left.search(page.read_text()), f"{page} shows a role unrendered"


# --- generated pages -----------------------------------------------------------------------


def test_every_generated_page_is_current():
    """Reference pages from the code, Results and Benchmarks from the committed JSON."""
    assert render_docs.stale_pages() == [], "stale generated pages: run make docs"


def test_every_scenario_field_has_a_type_a_unit_and_a_description():
    fields = [r for r in docs_reference.scenario_fields() if "section" not in r]
    assert len(fields) > 100
    missing = [r["path"] for r in fields if not r["doc"] or not r["unit"]]
    assert missing == [], f"fields without a #: comment or a unit: {missing}"
    page = (DOCS / "reference" / "scenario-yaml.md").read_text()
    for row in fields:
        assert f"| `{row['path']}` |" in page


def test_the_csv_how_to_names_every_column_the_loader_reads():
    from handover_drake.data.loaders import CSV_COLUMNS

    page = (DOCS / "how-to" / "learn-from-recordings.md").read_text()
    for column in (c for group in CSV_COLUMNS.values() for c in group):
        assert f"`{column}`" in page, column


# --- numbers -------------------------------------------------------------------------------


@pytest.mark.parametrize("page", MEASURED_PAGES)
def test_every_number_a_results_page_quotes_is_in_the_json(page):
    numbers, strings = json_numbers(RESULTS)
    text = (REPO / page).read_text()
    missing = [t for t in numbers_on_page(text) if not is_in_json(t, numbers, strings)]
    assert missing == [], f"{page} quotes numbers that docs/results/*.json does not hold"


@pytest.mark.parametrize("page", hand_written_pages(), ids=lambda p: str(p.relative_to(DOCS)))
def test_a_hand_written_page_types_no_number(page):
    """Measured numbers come through {result}, settings through {default} and {value}."""
    typed = numbers_on_page(page.read_text())
    assert typed == [], f"{page} types numbers by hand: {typed}"


def test_the_results_json_is_small_and_stamped():
    for path in RESULTS.glob("*.json"):
        data = json.loads(path.read_text())
        assert path.stat().st_size < 100_000, path
        stamp = data["stamp"]
        for key in ("commit", "date_utc", "cpu_model", "cores", "load_average_start",
                    "load_average_end", "python", "drake"):
            assert stamp[key] not in (None, ""), (path, key)


# --- the README ----------------------------------------------------------------------------


def test_the_readme_is_short():
    assert len((REPO / "README.md").read_text().splitlines()) <= 200


def svg_labels(svg: str) -> list[str]:
    return sorted(re.findall(r"<text[^>]*>([^<]*)</text>", svg))


def test_the_readme_figure_is_the_current_diagram(tmp_path):
    """docs/results/diagram.svg (make results) shows the systems and ports of today's
    diagram (its layout may differ between Graphviz builds; the labels may not)."""
    from handover_drake.cli import main

    assert main(["diagram", "--out", str(tmp_path / "d.svg")]) == 0
    fresh = svg_labels((tmp_path / "d.svg").read_text())
    assert len(fresh) > 10
    assert svg_labels((RESULTS / "diagram.svg").read_text()) == fresh, "run make results"


# --- summary.json --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fresh_summary(tmp_path_factory) -> dict:
    from handover_drake.cli import main

    out = tmp_path_factory.mktemp("simulate") / "run"
    assert main(["simulate", "--out", str(out), "--no-html", "--no-plots"]) == 0
    return json.loads((out / "summary.json").read_text())


def test_every_key_of_a_fresh_summary_is_described(fresh_summary):
    keys = docs_reference.flatten(fresh_summary)
    assert summary_keys.undescribed(keys) == [], "describe them in tools/summary_keys.py"


def test_every_description_is_of_a_key_the_example_run_writes():
    keys = docs_reference.flatten(docs_reference.example_summary()["summary"])
    assert summary_keys.unused_patterns(keys) == [], "a described key is gone"


def test_the_summary_reference_says_how_the_two_release_times_differ():
    page = (DOCS / "reference" / "summary-json.md").read_text()
    release, plant = (summary_keys.describe(k) for k in ("events.release",
                                                         "outcome.release_time_s"))
    assert "outcome.release_time_s" in release and "events.release" in plant
    assert "| `events.release` |" in page and "| `outcome.release_time_s` |" in page
