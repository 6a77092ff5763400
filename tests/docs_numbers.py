"""The numbers a documentation page quotes, and whether the results' JSON holds them.

:func:`numbers_on_page` finds every number in a Markdown page's prose and tables, after
removing what :data:`ALLOWED` lists (each with its reason): code, commands and roles,
the paper's section and equation numbers, versions, years, list numbering. A page of
results must hold no other number than one of :func:`json_numbers` shown at the precision
the page shows it (:func:`is_in_json`); a hand-written page, none at all: its measured
numbers come through the ``{result}`` role (rendered from the JSON at build time) and
its settings through ``{default}`` and ``{value}`` (rendered from the code).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

#: (pattern, why a number matched by it is not a measurement), removed before the search.
ALLOWED = [
    (r"```.*?```", "fenced code: commands, YAML and Python, whose numbers are arguments"),
    (r"`[^`]*`", "inline code and the roles {result}, {default}, {value}: identifiers, "
     "commands, and values rendered from the JSON or the code at build time"),
    (r"<!--.*?-->", "HTML comments (the generated pages' header)"),
    (r"\]\([^)]*\)", "link targets"),
    (r"\b(?:Tables?|Figures?|Figs?\.|[Ss]ections?|eqs?\.|Theorems?|Algorithm|cases?)"
     r"\s+\d+(?:\.\d+)?(?:\s*(?:[-–,]|and)\s*\d+(?:\.\d+)?)*",
     "the paper's table, figure, section, equation, theorem and case numbers"),
    (r"\b\d+-D\b", "dimensions of a state (6-D)"),
    (r"\bPython 3\.11\b", "the Python version the package supports"),
    (r"\b\d+(?:\.\d+){2,}\b", "versions of the package and its dependencies"),
    (r"\b95 % (?:Wilson )?interval", "the confidence level of an interval is its definition"),
    (r"\d{4}-\d\d-\d\dT[\d:]+Z", "the dates of the runs (from the JSON's stamps)"),
    (r"\b(?:19|20)\d\d\b", "years of publications and copyrights"),
    (r"arXiv:\S+", "arXiv identifiers"),
    (r"Systems \d+,", "a journal's volume"),
    (r"^\s*(?:#+\s+)?\d+\.\s", "the numbering of lists and of steps in headings"),
    (r"[<>=≺≻≤≥]\s*[01]\b", "comparisons with zero and one in definitions (x̂ < 0, A ≺ 0)"),
    (r"\[0, [12]\]", "the metrics' ranges, by their definition"),
]

NUMBER = re.compile(r"(?<![\w.\-−/])[-−]?\d+(?:\.\d+)?(?:e[-+]?\d+)?(?![\w])")


def prose(text: str) -> str:
    """``text`` without what :data:`ALLOWED` lists."""
    for pattern, _ in ALLOWED:
        text = re.sub(pattern, " ", text, flags=re.S | re.M)
    return text


def numbers_on_page(text: str) -> list[str]:
    return NUMBER.findall(prose(text))


def _walk(value, numbers: list, strings: list) -> None:
    if isinstance(value, bool) or value is None:
        return
    if isinstance(value, int | float):
        if math.isfinite(value):
            numbers.append(float(value))
    elif isinstance(value, str):
        strings.append(value)
    elif isinstance(value, dict):
        for k, v in value.items():
            strings.append(str(k))
            _walk(v, numbers, strings)
    elif isinstance(value, list):
        for v in value:
            _walk(v, numbers, strings)


def json_numbers(folder: Path) -> tuple[list[float], set[str]]:
    """Every number of ``folder/*.json``, and the number tokens of their strings (commit
    hashes, dates, commands, names)."""
    numbers: list[float] = []
    strings: list[str] = []
    for path in sorted(folder.glob("*.json")):
        _walk(json.loads(path.read_text()), numbers, strings)
    return numbers, {t for s in strings for t in NUMBER.findall(s)}


#: Scales a page may show a JSON value at: as it is, in per cent or cm (×100), in ms or
#: mm (×1000).
SCALES = (1.0, 100.0, 1000.0)


def is_in_json(token: str, numbers: list[float], string_tokens: set[str]) -> bool:
    """Whether ``token`` is a JSON value shown at the token's precision (at a scale of
    :data:`SCALES`), or a number inside one of the JSON's strings."""
    if token in string_tokens:
        return True
    x = float(token.replace("−", "-"))
    mantissa = token.replace("−", "").lstrip("-").split("e")[0]
    if "e" in token:
        digits = len(mantissa.replace(".", "").lstrip("0")) or 1
        return any(float(f"{v * k:.{digits}g}") == x for v in numbers for k in SCALES)
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return any(abs(round(v * k, decimals) - x) < 0.5 * 10 ** -(decimals + 3)
               for v in numbers for k in SCALES)
