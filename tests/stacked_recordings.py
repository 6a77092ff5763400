"""Real recordings stacked into training pairs the way a user with one file per recording
would stack them, with the true demonstration labels.

Each function returns ``(X, Y, labels)``: states ξ and velocities V of shape ``(N, d)``,
one recording after the other, and the index of the recording each pair comes from.
They read the files with numpy and the standard library only (not the package's
loaders), except the KTH clip and RoboTasks, which use them as a user of those formats
would.
"""

from __future__ import annotations

import csv
import gzip
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1] / "data"

#: Columns of an STL KTH handover file (``time``, then 9 per hand).
STL_GIVER_POSITION = slice(10, 13)
STL_GIVER_VELOCITY = slice(13, 16)
STL_TAKER_POSITION = slice(1, 4)


def _stack(parts):
    X = np.concatenate([p[0] for p in parts])
    Y = np.concatenate([p[1] for p in parts])
    labels = np.concatenate([np.full(len(p[0]), i) for i, p in enumerate(parts)])
    return X, Y, labels


def stl_handovers(max_files: int | None = None):
    """The STL KTH handovers: ``ξ = p_giver - p_taker - offset`` (offset: the mean final
    gap, so that handovers end near 0) and the file's giver velocity columns, one pair per
    row (80 per handover)."""
    files = sorted((DATA / "stl_kth_handovers" / "learning_data").glob("*.csv.gz"))
    rows = [np.loadtxt(f, delimiter=",", skiprows=1) for f in files[:max_files]]
    gaps = [r[:, STL_GIVER_POSITION] - r[:, STL_TAKER_POSITION] for r in rows]
    offset = np.mean([g[-1] for g in gaps], axis=0)
    return _stack([(g - offset, r[:, STL_GIVER_VELOCITY]) for g, r in zip(gaps, rows,
                                                                          strict=True)])


def robottasks(tasks=("pouring", "openbox", "bottle2shelf", "platestandingtolying")):
    """RoboTasks demonstrations through the package's loader and pairs (6-D target-frame
    pose state, 9 demonstrations per task), every task stacked."""
    from handover_drake.data import load_demonstrations, training_pairs

    parts = []
    for task in tasks:
        for demo in load_demonstrations(DATA / "robottasks" / f"{task}.npy", "robottasks"):
            parts.append(training_pairs([demo]))
    return _stack(parts)


def kth_clip():
    """The one KTH handover clip through the package's loader and pairs (6-D, 120 Hz)."""
    from handover_drake.data import load_demonstrations, training_pairs

    return _stack([training_pairs(load_demonstrations(DATA / "kth_handover_sample", "kth"))])


def vicon_clip(path: Path, segment: str = "right_hand", rate: float = 100.0):
    """One Vicon export of ``data/human_robot_animations``: the ``segment``'s position
    (mm -> m) between the clip's first two keyframes (the reach), empty rows filled by
    linear interpolation; ``ξ`` relative to its last position, ``V`` forward
    differences."""
    with gzip.open(path, "rt", encoding="utf-8-sig") as f:
        lines = list(csv.reader(f))
    names = lines[2]
    col = next(i for i, n in enumerate(names) if n.endswith(f":{segment}"))
    tx = col + 3  # RX RY RZ TX TY TZ
    data = np.array([[float(v) if v else np.nan for v in row[tx : tx + 3]]
                     for row in lines[5:] if row and row[0]])
    for j in range(3):
        bad = np.isnan(data[:, j])
        data[bad, j] = np.interp(np.flatnonzero(bad), np.flatnonzero(~bad), data[~bad, j])
    import json

    info = json.loads(path.with_name(path.name.replace(".csv.gz", "_info.json")).read_text())
    a, b = info["keyframes"][:2]
    p = data[a : b + 1] / 1000.0
    return p[:-1] - p[-1], np.diff(p, axis=0) * rate


def vicon_clips():
    """Every Vicon clip of ``data/human_robot_animations`` stacked (see :func:`vicon_clip`)."""
    folder = DATA / "human_robot_animations"
    files = sorted(folder.glob("*/*.csv.gz"))
    return _stack([vicon_clip(f) for f in files])


def lasa_shape(path: Path, shape: str):
    """The 7 demonstrations of one LASA shape (``.mat`` file under ``path``, mm and mm/s)
    with their recorded velocities; the set is not shipped."""
    from scipy.io import loadmat

    demos = loadmat(path / f"{shape}.mat")["demos"][0]
    return _stack([(d["pos"][0, 0].T, d["vel"][0, 0].T) for d in demos])
