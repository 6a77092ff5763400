"""Write README.md's bad-input table from tests/bad_input_cases.py (``make bad-input-table``).

The table sits between the markers ``bad_input_cases.README_START`` and ``README_END``;
``tests/test_bad_inputs.py`` fails while the README holds anything else there.
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from bad_input_cases import README_END, README_START, readme_table  # noqa: E402


def main() -> int:
    readme = REPO / "README.md"
    text = readme.read_text()
    if README_START not in text or README_END not in text:
        print(f"{readme}: the markers {README_START!r} and {README_END!r} are missing",
              file=sys.stderr)
        return 1
    head, rest = text.split(README_START, 1)
    tail = rest.split(README_END, 1)[1]
    new = f"{head}{README_START}\n{readme_table()}{README_END}{tail}"
    if new != text:
        readme.write_text(new)
        print(f"updated the bad-input table in {readme}")
    else:
        print(f"{readme}: the bad-input table is up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
