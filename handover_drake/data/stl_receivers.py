"""Recorded receivers from the STL KTH handovers: one handover of each of several participant
pairs, written as replay files that a scenario's replayed receiver plays
(``receiver.replay_file``, :func:`handover_drake.scenario.receiver_controller.replay_poses`).

The choice (:func:`select_handovers`), deterministic: the participant pairs in the order of
their number (P1, P2, ...), the first ``count`` of them that have a handover of set S1 (the
0.8 kg baton, the giver seeing); of each pair, among its S1 handovers, the one whose grasp
comes at the pair's median time from the start of the reach (the lower median of an even
count; of equal times, the lowest handover number).

The grasp (:func:`grasp_frame`): the STL set has no grip forces, so the grasp is the first
frame at which the two wrists are within :data:`GRASP_GAP` of their closest approach in the
handover (the set ends each handover at the end of the transfer, after the hands have
come together). On the shipped KTH sample, which has the forces, the rule lands on the
frame at which the taker's grip force passes 1 N (``tests/test_compare.py``).

The replay file (:func:`write_replay_file`): the handover from the start of the reach up
to its grasp, resampled from the set's 24 Hz to :data:`REPLAY_RATE` (the shipped sample's
rate, for which the replayed hand's smoothing is set) by a cubic spline through the
recorded (Kalman-filtered) positions, with the arrays of
:data:`~handover_drake.data.loaders.HAND_POSE_KEYS` and its ``grasp_frame`` (the last
frame). The set has positions only: both hands keep one orientation (identity), so a
replay of it moves the hand along the recorded path at the exchange orientation (as
``replay_rotation_scale: 0`` does with the sample).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from handover_drake.data.csvfiles import csv_files, csv_stem
from handover_drake.data.loaders import GRASP_FRAME_KEY, STL_COLUMNS, read_numeric_csv
from handover_drake.errors import DataError
from handover_drake.fileio import atomic_path

#: The grasp: the wrists within this distance of their closest approach, m.
GRASP_GAP = 0.01
#: Sample rate of the written replay files, Hz (the shipped KTH sample's).
REPLAY_RATE = 120.0
#: The set of the chosen handovers (S1: 0.8 kg baton, the giver seeing).
RECEIVER_SET = "S1"
#: How many participant pairs the comparison's replayed receivers come from by default.
DEFAULT_RECEIVERS = 10

_NAME = re.compile(r"^P(\d+)_S(\d+)_handover_(\d+)$")


def grasp_frame(taker_p, giver_p, gap: float = GRASP_GAP) -> int:
    """The first frame at which the wrists ``taker_p``, ``giver_p`` ``(T, 3)`` are within
    ``gap`` (m) of their closest distance in the recording."""
    d = np.linalg.norm(np.asarray(taker_p, float) - np.asarray(giver_p, float), axis=1)
    if d.size == 0 or not np.all(np.isfinite(d)):
        raise DataError("the grasp needs finite positions of both hands")
    return int(np.argmax(d <= d.min() + gap))


def stl_folder(path) -> Path:
    """The folder of STL handover files: ``path`` itself, or its ``learning_data/``."""
    path = Path(path)
    if not path.is_dir():
        raise DataError(f"{path} is not a folder of STL KTH handovers")
    if not csv_files(path) and (path / "learning_data").is_dir():
        path = path / "learning_data"
    return path


def read_handover(path) -> dict:
    """One STL handover file: ``t`` (s), ``taker_p`` and ``giver_p`` ``(T, 3)`` (m, the
    recording's frame between the chests, z up)."""
    header, data = read_numeric_csv(path, required=STL_COLUMNS)
    cols = data[:, [header.index(c) for c in STL_COLUMNS]]
    if len(cols) < 4 or not np.all(np.isfinite(cols)):
        raise DataError(f"{path}: an STL handover needs at least 4 finite rows")
    return {"t": cols[:, 0] - cols[0, 0], "giver_p": cols[:, 1:4], "taker_p": cols[:, 4:7]}


def _parsed_names(folder: Path) -> dict[int, list[tuple[int, Path]]]:
    """``{pair number: [(handover number, file), ...]}`` of the S1 files in ``folder``."""
    pairs: dict[int, list[tuple[int, Path]]] = {}
    for f in csv_files(folder):
        match = _NAME.match(csv_stem(f))
        if match and f"S{match.group(2)}" == RECEIVER_SET:
            pairs.setdefault(int(match.group(1)), []).append((int(match.group(3)), f))
    return pairs


def select_handovers(folder, count: int = DEFAULT_RECEIVERS) -> list[Path]:
    """The STL handover files of ``count`` participant pairs, one each (module docstring)."""
    folder = stl_folder(folder)
    pairs = _parsed_names(folder)
    if len(pairs) < count:
        raise DataError(f"{folder} has {RECEIVER_SET} handovers of {len(pairs)} participant "
                        f"pairs, fewer than the {count} asked for; give the STL KTH handovers "
                        "(files P<pair>_S<set>_handover_<n>.csv) or ask for fewer receivers")
    chosen = []
    for pair in sorted(pairs)[:count]:
        timed = []
        for number, f in pairs[pair]:
            h = read_handover(f)
            timed.append((float(h["t"][grasp_frame(h["taker_p"], h["giver_p"])]), number, f))
        timed.sort()
        chosen.append(timed[(len(timed) - 1) // 2][2])
    return chosen


def replay_arrays(handover: dict, rate: float = REPLAY_RATE) -> dict:
    """A handover of :func:`read_handover` up to its grasp, at ``rate`` Hz, as the arrays of
    a replay file (module docstring)."""
    k = grasp_frame(handover["taker_p"], handover["giver_p"])
    if k < 3:
        raise DataError(f"the grasp comes at frame {k}, too early for a reach to replay")
    t = handover["t"][:k + 1]
    n = round(t[-1] * rate) + 1
    t_new = np.linspace(0.0, t[-1], n)
    identity = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    arrays = {"t": t_new}
    for who in ("giver", "taker"):
        arrays[f"{who}_p"] = CubicSpline(t, handover[f"{who}_p"][:k + 1], axis=0)(t_new)
        arrays[f"{who}_Q"] = identity
    arrays[GRASP_FRAME_KEY] = np.array(n - 1)
    return arrays


def write_replay_file(source, out, rate: float = REPLAY_RATE) -> Path:
    """Write the replay file of the STL handover ``source`` to ``out`` (``.npz``), atomically;
    it also names its ``source`` (the file's name)."""
    arrays = replay_arrays(read_handover(source), rate)
    arrays["source"] = np.array(Path(source).name)
    with atomic_path(out, suffix=".npz") as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    return Path(out)
