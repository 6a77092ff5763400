"""Write the docs' generated pages (``make docs`` runs it before Sphinx).

    .venv/bin/python tools/render_docs.py           # write the pages that changed
    .venv/bin/python tools/render_docs.py --check   # list stale pages, exit 1 if any

The reference pages come from the code (``tools/docs_reference.py``: scenario fields,
``summary.json`` keys, exit statuses, the bad-input catalogue) and the Results and
Benchmarks pages from ``docs/results/*.json`` (``tools/render_results.py``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
sys.path.insert(0, str(TOOLS))

import docs_reference  # noqa: E402
import render_results  # noqa: E402

DOCS = TOOLS.parent / "docs"


def generated_pages() -> dict[str, str]:
    """``{path relative to docs/: text}`` of every generated page."""
    return {**docs_reference.pages(), **render_results.pages()}


def stale_pages(pages: dict[str, str] | None = None) -> list[str]:
    pages = generated_pages() if pages is None else pages
    return [name for name, text in pages.items()
            if not (DOCS / name).is_file() or (DOCS / name).read_text() != text]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if stale")
    args = parser.parse_args(argv)
    pages = generated_pages()
    stale = stale_pages(pages)
    if args.check:
        for name in stale:
            print(f"docs/{name} is stale: run make docs", file=sys.stderr)
        return 1 if stale else 0
    from handover_drake.fileio import write_text

    for name in stale:
        write_text(DOCS / name, pages[name])
        print(f"wrote docs/{name}")
    if not stale:
        print("the generated pages are up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
