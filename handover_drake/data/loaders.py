"""Readers for recorded demonstrations; each returns a list of :class:`Demonstration`.

``load_demonstrations(path, format, **options)`` with ``format`` one of:

``"kth"``
    Motion-capture bone-pose CSV folders as in the KTH handover data set
    (Khanna et al., RO-MAN 2023) and the YCB handover data set: one folder per
    handover holding ``giver_<bone>_pose_saved.csv`` and ``taker_<bone>_pose_saved.csv``
    (any file name containing ``giver_<bone>`` / ``taker_<bone>`` is accepted), each
    with the header ``x,y,z,q0,q1,q2,q3``: metres, then a unit quaternion stored
    **scalar-last** (qx, qy, qz, qw) although the header says q0..q3. No time
    column: rows are frames at ``rate`` Hz (120). ``path`` is such a folder or any
    folder above several of them (searched recursively). The giver's hand is the
    demonstration; the taker's hand gives the target through
    :func:`~handover_drake.data.demonstration.giver_target_pose` (rotated 180° about
    its y-axis, plus ``target_offset`` in the taker's hand frame), per sample.
``"stl"``
    The preprocessed KTH handovers of the STL-handovers repository (Fredberg 2023):
    CSV files with a ``time`` column and ``x/y/z``, ``dx/dy/dz``, ``ddx/ddy/ddz`` of
    ``taker_RHand`` and ``giver_RHand`` (m, m/s, m/s², 24 Hz, in a frame centred
    between the chests). Positions only, so ``Q`` is ``None``; the target is the
    taker's moving hand plus ``target_offset`` (in the recording frame, which is
    also the target frame's orientation). ``path`` is a file or a folder of them
    (``learning_data/`` is looked into if present).
``"robottasks"``
    RoboTasks ``.npy`` arrays (Auddy et al. 2023) of shape (demos, samples, 7):
    ``px, py, pz, qw, qx, qy, qz``, scalar-first, positions in centimetres (converted
    to metres; ``units="m"`` to keep them). No time stamps: samples at ``rate`` Hz
    (assumed 100). Each demonstration's target is its own final pose.
    ``path`` is a file or a folder of them.
``"lasa"``
    LASA handwriting ``.mat`` files (Khansari-Zadeh & Billard) from a path the user
    gives (the set is not redistributed with this package): a struct array ``demos``
    of cells with fields ``pos`` (2×N), ``t`` (1×N), ``vel``, ``acc``, ``dt``. Planar;
    positions in millimetres converted to metres (``units="mm"``; ``"m"`` keeps
    them); the target is the origin, where LASA motions end.
``"csv"``
    A plain CSV with a header, one file per demonstration (``path`` is a file or a
    folder of ``*.csv``). Columns (see :data:`CSV_COLUMNS`):
    ``t`` (s), ``x, y, z`` (m) required; ``qw, qx, qy, qz`` (scalar-first) optional;
    then optionally either the giver's target pose per sample ``target_x, target_y,
    target_z[, target_qw, target_qx, target_qy, target_qz]`` or the receiver's hand
    pose ``receiver_x, ..., receiver_qz`` (turned into the target as for ``kth``).
    Without either, the target is the demonstration's final pose.
``"vicon"``
    Vicon Nexus segment-pose exports with an ``NAME_info.json`` per clip, as in
    ``data/human_robot_animations`` (a person presenting an object to a robot, or taking
    one): the reach of the hand holding the object, ending still at its own final pose,
    which is its target; 100 Hz, mm and rotation vectors converted to metres and
    quaternions, glitches and short gaps repaired. See :mod:`handover_drake.data.vicon`.

``"mcap"``
    MCAP recordings, one demonstration per file: a hand pose topic and a target or
    receiver pose topic (:mod:`handover_drake.data.mcap_loader`).

Every CSV file may also be gzip-compressed, named ``NAME.csv.gz`` (how the recordings
in the repository's ``data/`` folder are stored): wherever a ``.csv`` file is read or
searched for, ``.csv.gz`` is read the same way. A folder holding the same ``NAME`` both
ways is an error (one of the two would be read twice).

Every problem with a file raises :class:`~handover_drake.errors.DataError`
naming the file, the row or sample, and what is wrong.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.io import loadmat
from scipy.io.matlab import MatReadError

from handover_drake.data.csvfiles import csv_files, read_csv_rows
from handover_drake.data.demonstration import Demonstration, giver_target_pose
from handover_drake.data.mcap_loader import load_mcap
from handover_drake.data.vicon import load_vicon
from handover_drake.errors import DataError
from handover_drake.fileio import atomic_path, write_text
from handover_drake.geometry import UNIT_QUATERNION_TOLERANCE

FORMATS = ("kth", "stl", "robottasks", "lasa", "csv", "vicon", "mcap")

#: Header of a KTH/YCB bone-pose file (the quaternion is stored scalar-last).
KTH_POSE_COLUMNS = ("x", "y", "z", "q0", "q1", "q2", "q3")
KTH_RATE_HZ = 120.0

STL_COLUMNS = ("time", "x_giver_RHand", "y_giver_RHand", "z_giver_RHand",
               "x_taker_RHand", "y_taker_RHand", "z_taker_RHand")

ROBOTTASKS_RATE_HZ = 100.0

#: Columns of the plain CSV format, in groups: required, orientation, target, receiver.
CSV_COLUMNS = {
    "required": ("t", "x", "y", "z"),
    "orientation": ("qw", "qx", "qy", "qz"),
    "target": ("target_x", "target_y", "target_z"),
    "target_orientation": ("target_qw", "target_qx", "target_qy", "target_qz"),
    "receiver": ("receiver_x", "receiver_y", "receiver_z",
                 "receiver_qw", "receiver_qx", "receiver_qy", "receiver_qz"),
}


def load_demonstrations(path, format: str, **options) -> list[Demonstration]:
    """Read every demonstration under ``path`` in ``format`` (see the module docstring)."""
    readers = {"kth": load_kth, "stl": load_stl, "robottasks": load_robottasks,
               "lasa": load_lasa, "csv": load_csv, "vicon": load_vicon, "mcap": load_mcap}
    if format not in readers:
        raise DataError(f"unknown data format {format!r}; choose one of {', '.join(FORMATS)}")
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: no such file or folder")
    try:
        return readers[format](path, **options)
    except TypeError as exc:
        if "unexpected keyword" in str(exc):
            raise DataError(f"option not understood by the {format!r} loader: {exc}") from None
        raise


# ---------------------------------------------------------------------------
# A strict numeric CSV reader
# ---------------------------------------------------------------------------


def read_numeric_csv(path, required=None, allowed=None):
    """Read a CSV file (``.csv`` or gzip ``.csv.gz``) with one header row and numeric fields.

    Returns ``(columns, data)`` with ``data`` of shape ``(rows, columns)``. Raises
    :class:`DataError` naming the file and the row for an empty file, a missing
    or unknown column, a short (truncated) or long row, or a field that is not a
    number. ``NaN`` fields are read as NaN (the demonstration rejects them, naming
    the sample).
    """
    path = Path(path)
    rows = [r for r in read_csv_rows(path) if any(field.strip() for field in r)]
    if not rows:
        raise DataError(f"{path}: the file is empty; expected a header row and data rows")
    header = [h.strip() for h in rows[0]]
    if required is not None:
        missing = [c for c in required if c not in header]
        if missing:
            raise DataError(
                f"{path}: wrong columns: missing {', '.join(missing)}; found "
                f"{', '.join(header)}. Expected columns: {', '.join(required)}."
            )
    if allowed is not None:
        extra = [c for c in header if c not in allowed]
        if extra:
            raise DataError(
                f"{path}: wrong columns: unknown {', '.join(extra)}; allowed: {', '.join(allowed)}."
            )
    if len(set(header)) != len(header):
        raise DataError(f"{path}: a column name appears twice in the header: {', '.join(header)}")
    if len(rows) < 2:
        raise DataError(f"{path}: the file has a header but no data rows")
    data = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise DataError(
                f"{path}: line {i} has {len(row)} fields but the header has {len(header)} "
                "(truncated or malformed file)."
            )
        for j, field in enumerate(row):
            try:
                data[i - 2, j] = float(field)
            except ValueError:
                raise DataError(
                    f"{path}: line {i}, column {header[j]!r}: {field.strip()!r} is not a number"
                ) from None
    return header, data


def _columns(header, data, names):
    return data[:, [header.index(c) for c in names]]


# ---------------------------------------------------------------------------
# KTH / YCB motion-capture folders
# ---------------------------------------------------------------------------


def _bone_file(folder: Path, who: str, bone: str) -> Path | None:
    hits = csv_files(folder, f"*{who}_{bone}*")
    exact = [f for f in hits if f.name.startswith(f"{who}_{bone}_")]
    hits = exact or hits
    if len(hits) > 1:
        raise DataError(
            f"{folder}: several files match {who}_{bone}: {', '.join(h.name for h in hits)}; "
            "keep one per handover folder."
        )
    return hits[0] if hits else None


def kth_folders(path, giver_bone: str = "RHand") -> list[Path]:
    """Handover folders under ``path`` (itself, or any folder below with a giver file)."""
    path = Path(path)
    if path.is_file():
        raise DataError(f"{path}: the kth format reads a folder of bone-pose CSV files, not a file")
    if _bone_file(path, "giver", giver_bone) is not None:
        return [path]
    folders = sorted({f.parent for f in csv_files(path, f"*giver_{giver_bone}*", recursive=True)})
    if not folders:
        raise DataError(
            f"{path}: no handover recordings found: expected a folder holding "
            f"giver_{giver_bone}_pose_saved.csv and taker_{giver_bone}_pose_saved.csv "
            "(or .csv.gz; or folders of them below it)."
        )
    return folders


def read_bone_pose(path) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``(N, 3)`` and scalar-first quaternions ``(N, 4)`` of a bone-pose CSV.

    The file stores the quaternion scalar-last (x, y, z, w) under the header
    ``q0..q3``; it is reordered to (w, x, y, z).
    """
    header, data = read_numeric_csv(path, required=KTH_POSE_COLUMNS, allowed=KTH_POSE_COLUMNS)
    pose = _columns(header, data, KTH_POSE_COLUMNS)
    return pose[:, :3], pose[:, [6, 3, 4, 5]]


def load_kth(path, *, rate: float = KTH_RATE_HZ, giver_bone: str = "RHand",
             taker_bone: str | None = None, target_offset=(0.0, 0.0, 0.0)):
    """KTH/YCB bone-pose folders; see the module docstring."""
    taker_bone = taker_bone or giver_bone
    _check_rate(rate)
    demos = []
    for folder in kth_folders(path, giver_bone):
        giver = _bone_file(folder, "giver", giver_bone)
        taker = _bone_file(folder, "taker", taker_bone)
        if taker is None:
            raise DataError(
                f"{folder}: found {giver.name} but no taker_{taker_bone} pose file; "
                "each handover folder needs both hands."
            )
        p_g, q_g = read_bone_pose(giver)
        p_t, q_t = read_bone_pose(taker)
        if p_g.shape[0] != p_t.shape[0]:
            raise DataError(
                f"{folder}: {giver.name} has {p_g.shape[0]} rows but {taker.name} has "
                f"{p_t.shape[0]}; the two hands must be recorded frame by frame."
            )
        _check_pose(p_t, q_t, taker)
        p_d, q_d = giver_target_pose(p_t, q_t / np.linalg.norm(q_t, axis=1, keepdims=True),
                                     target_offset)
        demos.append(Demonstration(
            t=np.arange(p_g.shape[0]) / rate, p=p_g, Q=q_g, target_p=p_d, target_Q=q_d,
            source=str(giver),
            meta={"format": "kth", "rate_hz": rate, "taker_file": str(taker),
                  "receiver_p": p_t, "receiver_Q": q_t},
        ))
    return demos


def _check_pose(p, q, path, what=""):
    """Reject a receiver pose sequence with NaN rows or non-unit quaternions, naming the sample."""
    bad_finite = ~(np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(q), axis=1))
    if np.any(bad_finite):
        i = int(np.argmax(bad_finite))
        raise DataError(f"{path}: sample {i}: {what}pose is NaN or inf; remove or fill that row")
    n = np.linalg.norm(q, axis=1)
    bad = np.abs(n - 1) > UNIT_QUATERNION_TOLERANCE
    if np.any(bad):
        i = int(np.argmax(bad))
        raise DataError(
            f"{path}: sample {i}: {what}quaternion is not unit length (|Q| = {n[i]:.4g}, "
            f"tolerance {UNIT_QUATERNION_TOLERANCE:g}); check the column order and units."
        )


def _check_rate(rate):
    if not (isinstance(rate, int | float) and rate > 0 and math.isfinite(rate)):
        raise DataError(f"sample rate must be a positive number of Hz; got {rate!r}")


# ---------------------------------------------------------------------------
# STL KTH handovers (positions only, both hands moving)
# ---------------------------------------------------------------------------


def _files(path: Path, pattern: str, what: str) -> list[Path]:
    if path.is_file():
        return [path]
    files = sorted(f for f in path.glob(pattern) if f.is_file())
    if not files:
        raise DataError(f"{path}: no {what} files ({pattern}) in this folder")
    return files


def _csv_inputs(path: Path, what: str) -> list[Path]:
    """``path`` itself if it is a file, else its ``*.csv`` and ``*.csv.gz`` files."""
    if path.is_file():
        return [path]
    files = csv_files(path)
    if not files:
        raise DataError(f"{path}: no {what} files (*.csv or *.csv.gz) in this folder")
    return files


def load_stl(path, *, target_offset=(0.0, 0.0, 0.0)):
    """Preprocessed STL KTH handover CSV files; see the module docstring."""
    path = Path(path)
    if path.is_dir() and not csv_files(path) and (path / "learning_data").is_dir():
        path = path / "learning_data"
    offset = np.asarray(target_offset, float)
    if offset.shape != (3,):
        raise DataError(f"target offset must be 3 numbers (metres); got {target_offset!r}")
    demos = []
    for f in _csv_inputs(path, "STL handover CSV"):
        header, data = read_numeric_csv(f, required=STL_COLUMNS)
        cols = _columns(header, data, STL_COLUMNS)
        demos.append(Demonstration(
            t=cols[:, 0], p=cols[:, 1:4], Q=None, target_p=cols[:, 4:7] + offset,
            target_Q=None, source=str(f),
            meta={"format": "stl", "receiver_p": cols[:, 4:7]},
        ))
    return demos


# ---------------------------------------------------------------------------
# RoboTasks .npy
# ---------------------------------------------------------------------------

_LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}


def _scale(units: str) -> float:
    if units not in _LENGTH_UNITS:
        raise DataError(f"unknown length unit {units!r}; choose one of {', '.join(_LENGTH_UNITS)}")
    return _LENGTH_UNITS[units]


def load_robottasks(path, *, rate: float = ROBOTTASKS_RATE_HZ, units: str = "cm"):
    """RoboTasks ``.npy`` pose arrays; see the module docstring."""
    _check_rate(rate)
    scale = _scale(units)
    demos = []
    for f in _files(Path(path), "*.npy", "RoboTasks .npy"):
        try:
            arr = np.load(f, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise DataError(f"{f}: not a readable .npy array ({exc})") from None
        if arr.ndim != 3 or arr.shape[2] != 7 or not np.issubdtype(arr.dtype, np.number):
            raise DataError(
                f"{f}: expected a numeric array of shape (demos, samples, 7) with columns "
                f"px, py, pz, qw, qx, qy, qz; got {arr.dtype} {arr.shape}"
            )
        for k in range(arr.shape[0]):
            p = arr[k, :, :3] * scale
            q = arr[k, :, 3:]
            src = f"{f} [demonstration {k}]"
            if not np.all(np.isfinite(arr[k, -1])):
                raise DataError(f"{src}: sample {arr.shape[1] - 1}: final pose is NaN or inf")
            demos.append(Demonstration(
                t=np.arange(arr.shape[1]) / rate, p=p, Q=q, target_p=p[-1],
                target_Q=q[-1] / np.linalg.norm(q[-1]), source=src,
                meta={"format": "robottasks", "rate_hz": rate, "units": units},
            ))
    return demos


# ---------------------------------------------------------------------------
# LASA handwriting .mat
# ---------------------------------------------------------------------------


def load_lasa(path, *, units: str = "mm"):
    """LASA handwriting ``.mat`` files; see the module docstring."""
    scale = _scale(units)
    demos = []
    for f in _files(Path(path), "*.mat", "LASA .mat"):
        try:
            mat = loadmat(f, simplify_cells=True)
        except (MatReadError, ValueError, OSError, TypeError, IndexError, KeyError) as exc:
            raise DataError(f"{f}: not a readable MATLAB file ({exc})") from None
        if "demos" not in mat:
            raise DataError(f"{f}: no variable 'demos'; a LASA file holds a cell array 'demos'")
        cells = mat["demos"]
        if isinstance(cells, dict):
            cells = [cells]
        for k, cell in enumerate(np.atleast_1d(np.asarray(cells, dtype=object)).ravel()):
            src = f"{f} [demos{{{k + 1}}}]"
            if not isinstance(cell, dict) or "pos" not in cell or "t" not in cell:
                raise DataError(f"{src}: expected a struct with fields pos (2×N) and t (1×N)")
            pos = np.atleast_2d(np.asarray(cell["pos"], dtype=float))
            t = np.ravel(np.asarray(cell["t"], dtype=float))
            if pos.shape[0] != 2 or pos.shape[1] != t.size:
                raise DataError(f"{src}: pos must be 2×N and t 1×N; got {pos.shape} and {t.size}")
            demos.append(Demonstration(
                t=t, p=pos.T * scale, Q=None, target_p=np.zeros(2), source=src,
                meta={"format": "lasa", "units": units},
            ))
    return demos


# ---------------------------------------------------------------------------
# Plain CSV
# ---------------------------------------------------------------------------


def load_csv(path, *, target_offset=(0.0, 0.0, 0.0)):
    """Plain CSV demonstrations; see the module docstring and :data:`CSV_COLUMNS`."""
    allowed = [c for group in CSV_COLUMNS.values() for c in group]
    demos = []
    for f in _csv_inputs(Path(path), "CSV"):
        header, data = read_numeric_csv(f, required=CSV_COLUMNS["required"], allowed=allowed)
        has = {g: [c in header for c in cols] for g, cols in CSV_COLUMNS.items()}
        for group, flags in has.items():
            if any(flags) and not all(flags):
                missing = [c for c, ok in zip(CSV_COLUMNS[group], flags, strict=True) if not ok]
                raise DataError(f"{f}: wrong columns: {group} columns incomplete, missing "
                                f"{', '.join(missing)}")
        if any(has["target"]) and any(has["receiver"]):
            raise DataError(f"{f}: give either target_* or receiver_* columns, not both")
        if any(has["target_orientation"]) and not any(has["target"]):
            raise DataError(f"{f}: target_q* columns need target_x, target_y, target_z")

        def cols(group, header=header, data=data):
            return _columns(header, data, CSV_COLUMNS[group])

        req = cols("required")
        t, p = req[:, 0], req[:, 1:4]
        Q = cols("orientation") if all(has["orientation"]) else None
        if all(has["receiver"]):
            rec = cols("receiver")
            _check_pose(rec[:, :3], rec[:, 3:], f, "receiver ")
            p_d, q_d = giver_target_pose(rec[:, :3], rec[:, 3:], target_offset)
        elif all(has["target"]):
            p_d = cols("target")
            q_d = cols("target_orientation") if all(has["target_orientation"]) else None
        else:  # validate the motion first, then take its final pose as the target
            base = Demonstration(t=t, p=p, Q=Q, target_p=np.zeros(3), source=str(f))
            p_d, q_d = base.p[-1], (None if Q is None else base.Q[-1])
        demos.append(Demonstration(t=t, p=p, Q=Q, target_p=p_d, target_Q=q_d, source=str(f),
                                   meta={"format": "csv"}))
    return demos


# ---------------------------------------------------------------------------
# Both hands of a recording as one small .npz (the shipped replay excerpt)
# ---------------------------------------------------------------------------

HAND_POSE_KEYS = ("t", "giver_p", "giver_Q", "taker_p", "taker_Q")
#: The arrays of them a replayed receiver needs (``receiver.replay_file`` of a scenario).
RECEIVER_REPLAY_KEYS = ("t", "taker_p", "taker_Q", "giver_p")
#: An optional array of a hand-pose file: the frame of its recorded grasp (one integer;
#: without it a replay takes the shipped KTH sample's, ``KTH_GRASP_FRAME``).
GRASP_FRAME_KEY = "grasp_frame"


def export_hand_poses(folder, out, *, rate: float = KTH_RATE_HZ, giver_bone: str = "RHand",
                      taker_bone: str | None = None, frames=None):
    """Write the giver's and taker's hand poses of one ``kth`` folder to ``out`` (``.npz``).

    Keys :data:`HAND_POSE_KEYS`: ``t`` (s), positions (m, world frame of the recording) and
    scalar-first, sign-continuous quaternions; ``frames`` is an optional ``(start, stop)``.
    This is how ``handover_drake/resources/kth_sample_hands.npz`` was made.
    """
    taker_bone = taker_bone or giver_bone
    (demo,) = load_kth(folder, rate=rate, giver_bone=giver_bone, taker_bone=taker_bone)
    taker = Demonstration(t=demo.t, p=demo.meta["receiver_p"], Q=demo.meta["receiver_Q"],
                          target_p=np.zeros(3), source=demo.meta["taker_file"])
    sl = slice(*frames) if frames is not None else slice(None)
    arrays = {"t": demo.t[sl] - demo.t[sl][0], "giver_p": demo.p[sl], "giver_Q": demo.Q[sl],
              "taker_p": taker.p[sl], "taker_Q": taker.Q[sl]}
    with atomic_path(out, suffix=".npz") as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    return Path(out)


def read_hand_poses(path, keys=HAND_POSE_KEYS, optional=()) -> dict:
    """Read the arrays ``keys`` (default :data:`HAND_POSE_KEYS`) of a hand-pose ``.npz``
    (written by :func:`export_hand_poses`, e.g. the shipped ``kth_sample_hands.npz``), as
    floats, and those of ``optional`` that the file has; every hand with both ``_p`` and
    ``_Q`` among them is validated (shapes, finiteness, unit quaternions). Raises
    :class:`DataError` for a missing or unreadable file or a missing array. The one reader
    of these files (the replayed receiver of the scenario and
    :class:`~handover_drake.systems.hand_targets.ReplayedHandTarget` use it)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"hand-pose file {path} not found; give an .npz with arrays "
                        f"{list(keys)} (export_hand_poses writes one)")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in keys if k not in z.files]
            if missing:
                raise DataError(f"{path} lacks the array(s) {missing}; it has "
                                f"{sorted(z.files)}")
            arrays = {k: np.array(z[k], dtype=float) for k in keys}
            arrays.update({k: np.array(z[k], dtype=float) for k in optional if k in z.files})
    except DataError:
        raise
    except (OSError, ValueError, EOFError, AttributeError) as exc:
        raise DataError(f"{path}: not a readable hand-pose .npz ({exc})") from None
    for who in sorted({k[:-2] for k in keys if k.endswith(("_p", "_Q"))}):
        if f"{who}_p" in arrays and f"{who}_Q" in arrays:
            Demonstration(t=arrays["t"], p=arrays[f"{who}_p"], Q=arrays[f"{who}_Q"],
                          target_p=np.zeros(3), source=f"{path} ({who})")
    return arrays


def write_csv(demo: Demonstration, path) -> Path:
    """Write ``demo`` as a plain CSV (the ``csv`` format), atomically.

    Columns ``t, x, y, z``, then ``qw, qx, qy, qz`` if it has orientations, then the
    per-sample target pose ``target_x, ..., target_qz`` (the receiver-hand form is
    not written: the target is already the giver's target).
    """
    if demo.p.shape[1] != 3:
        raise DataError(f"{demo.source}: the csv format holds 3-D positions only")
    header = list(CSV_COLUMNS["required"])
    cols = [demo.t[:, None], demo.p]
    if demo.Q is not None:
        header += CSV_COLUMNS["orientation"]
        cols.append(demo.Q)
    header += CSV_COLUMNS["target"]
    cols.append(demo.target_positions())
    if demo.target_Q is not None:
        header += CSV_COLUMNS["target_orientation"]
        cols.append(demo.target_quaternions())
    rows = np.concatenate(cols, axis=1)
    lines = [",".join(header)] + [",".join(f"{v:.10g}" for v in r) for r in rows]
    write_text(path, "\n".join(lines) + "\n")
    return Path(path)
