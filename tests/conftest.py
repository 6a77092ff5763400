"""Shared fixtures: the real data sets shipped in the repository's data/, seeded generators."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
import pytest
from hypothesis import settings

matplotlib.use("Agg")

# Property tests check results, not speed (speed lives in benchmarks/): no per-example
# deadline, which a busy machine would break.
settings.register_profile("handover_drake", deadline=None)
settings.load_profile("handover_drake")

REPO = Path(__file__).resolve().parents[1]
REPO_DATA = REPO / "data"


@pytest.fixture(scope="session")
def repo_data() -> Path:
    """The repository's ``data/`` folder of real recordings (read-only; see data/README.md)."""
    if not (REPO_DATA / "README.md").is_file():
        pytest.fail(f"the repository's data folder {REPO_DATA} is missing; it ships with the "
                    "repository (git checkout -- data)")
    return REPO_DATA


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def decompress_csv(src: Path, dst_folder: Path) -> Path:
    """Write ``src`` (a shipped ``NAME.csv.gz``) into ``dst_folder`` as the plain ``NAME.csv``
    of the original recording; returns the new file."""
    import gzip
    import shutil

    dst_folder.mkdir(parents=True, exist_ok=True)
    dst = dst_folder / src.name.removesuffix(".gz")
    with gzip.open(src, "rb") as f_in, open(dst, "wb") as f_out:
        shutil.copyfileobj(f_in, f_out)
    return dst


@pytest.fixture(scope="session")
def plain_copy():
    """``plain_copy(src, dst_folder)``: the uncompressed original of a shipped ``.csv.gz``."""
    return decompress_csv
