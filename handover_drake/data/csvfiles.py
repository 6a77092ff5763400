"""CSV files, plain or gzip-compressed: finding them and reading their rows.

The recordings in the repository's ``data/`` folder are stored as ``NAME.csv.gz``; a
user's own uncompressed copy ``NAME.csv`` is read the same way. Every reader of a CSV
format in :mod:`handover_drake.data` goes through these helpers, so both forms work
everywhere and a broken file is reported in one line naming it.
"""

from __future__ import annotations

import csv
import gzip
import zlib
from pathlib import Path

from handover_drake.errors import DataError

#: File endings read as CSV: plain, and gzip-compressed.
CSV_SUFFIXES = (".csv", ".csv.gz")


def is_csv(path) -> bool:
    """True if ``path`` is named like a CSV file, plain (``.csv``) or gzip (``.csv.gz``)."""
    return Path(path).name.lower().endswith(CSV_SUFFIXES)


def csv_stem(path) -> str:
    """The file name without ``.csv`` or ``.csv.gz``."""
    name = Path(path).name
    for suffix in sorted(CSV_SUFFIXES, key=len, reverse=True):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return Path(path).stem


def csv_files(folder, pattern: str = "*", *, recursive: bool = False) -> list[Path]:
    """CSV files ``pattern + .csv`` or ``pattern + .csv.gz`` in ``folder``, sorted by name.

    Raises :class:`DataError` if one name is there both plain and compressed.
    """
    folder = Path(folder)
    find = folder.rglob if recursive else folder.glob
    files = sorted({f for suffix in CSV_SUFFIXES for f in find(pattern + suffix) if f.is_file()})
    seen: dict[Path, Path] = {}
    for f in files:
        key = f.parent / csv_stem(f)
        if key in seen:
            raise DataError(
                f"{f.parent}: {seen[key].name} and {f.name} are the same recording, plain and "
                "compressed; keep one of them in this folder."
            )
        seen[key] = f
    return files


def open_csv_text(path):
    """Open a CSV file for reading as text, decompressing it if it ends in ``.gz``.

    A byte-order mark at the start (Vicon's exports have one) is dropped."""
    path = Path(path)
    if path.name.lower().endswith(".gz"):
        return gzip.open(path, "rt", newline="", encoding="utf-8-sig")
    return open(path, newline="", encoding="utf-8-sig")


def read_csv_rows(path) -> list[list[str]]:
    """Every row of a CSV file as a list of strings (blank rows included).

    Raises :class:`DataError` naming the file if it is not text, not a readable gzip
    file (corrupt or truncated), or cannot be read.
    """
    path = Path(path)
    try:
        with open_csv_text(path) as f:
            return list(csv.reader(f))
    except UnicodeDecodeError:
        raise DataError(f"{path}: not a text CSV file") from None
    except (gzip.BadGzipFile, EOFError, zlib.error) as exc:
        raise DataError(f"{path}: not a readable gzip-compressed CSV file ({exc or 'truncated'});"
                        " decompress it with gunzip to check, or use the plain .csv") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read: {exc.strerror}") from None
