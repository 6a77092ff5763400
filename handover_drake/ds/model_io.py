"""Model files: a compressed ``.npz`` of the model arrays plus a JSON header (layout and
writer in :mod:`handover_drake.ds.model_format`), or a SEDS toolbox ``.mat``.

The header (array ``header``, a JSON string) holds the format name and version, d,
K, the learning method and solver, the stability margin (in the model's Lyapunov
metric, array ``metric``; format 1 files have none and read as ``P = I``), whether
the model is certified stable, how K, ε, the metric and the gating were chosen
(``selection``, with the validation scores), and the training summary
(``model.info``). Loading checks the header, every array's shape and values, and
recomputes the margin: a corrupt, truncated, mislabelled or future-version file
raises :class:`ModelError`. Files are written atomically (temporary name, then rename).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from handover_drake.ds.gmr import GMRDynamicalSystem
from handover_drake.ds.model_format import (
    ARRAY_SHAPES,
    FORMAT_NAME,
    FORMAT_VERSION,
    save_model,
)
from handover_drake.ds.seds_mat import export_seds_mat, import_seds_mat
from handover_drake.errors import DataError, HandoverError, ModelError

#: Arrays a file of an older format version may lack, with the value they then take:
#: version 1 had no learned Lyapunov metric (``P = I``).
OPTIONAL_ARRAYS = {"metric": lambda K, d: np.eye(d)}

#: Allowed difference between the recorded and the recomputed margin.
_MARGIN_ATOL = 1e-9


def save_any_model(model: GMRDynamicalSystem, path, like=None) -> Path:
    """Write ``model`` to ``path`` in the format its suffix (or that of ``like``) names:
    ``.mat`` the SEDS toolbox layout (:func:`~handover_drake.ds.seds_mat.export_seds_mat`),
    anything else this package's ``.npz``."""
    suffix = Path(like if like is not None else path).suffix.lower()
    if suffix == ".mat":
        return export_seds_mat(model, path)
    return save_model(model, path)


#: The first bytes of a NumPy ``.npy`` array file and of a MATLAB ``.mat`` file.
_NPY_MAGIC = b"\x93NUMPY"
_MAT_MAGIC = b"MATLAB"


def check_model_file(path) -> Path:
    """Raise :class:`ModelError` unless ``path`` is an existing file that can be a model
    (an ``.npz`` archive or a SEDS toolbox ``.mat``): a folder, a ``.npy`` array, a
    MATLAB file named ``.npz`` are named as what they are."""
    path = Path(path)
    if path.is_dir():
        raise ModelError(f"{path} is a folder; give a model file (.npz written by "
                         "`handover-drake train`, or a SEDS toolbox .mat)")
    if not path.is_file():
        raise ModelError(
            f"model file {path} not found; train one with `handover-drake train` or pass the "
            "path of an existing .npz model"
        )
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError as exc:
        raise ModelError(f"cannot read model file {path}: {exc.strerror}") from None
    if head.startswith(_NPY_MAGIC):
        raise ModelError(
            f"{path} is a NumPy .npy array (a data set?), not a model; a model is the .npz "
            "written by `handover-drake train` (or a SEDS toolbox .mat)")
    if head.startswith(_MAT_MAGIC) and path.suffix.lower() != ".mat":
        raise ModelError(f"{path} is a MATLAB file; name it .mat to read it as a SEDS model")
    return path


def _describe(path: Path) -> str:
    """What a file that is not a zip archive looks like: empty, text, or other bytes (a
    NumPy ``.npy`` array is named by :func:`check_model_file` already)."""
    head = path.read_bytes()[:512]
    if not head:
        return "empty"
    try:
        head.decode("utf-8")
    except UnicodeDecodeError:
        return "binary data of another kind"
    return "text"


def load_model(path) -> GMRDynamicalSystem:
    """Read a model written by :func:`save_model` (``.npz``) or a SEDS toolbox ``.mat``
    (:func:`~handover_drake.ds.seds_mat.import_seds_mat`); raise :class:`ModelError` if it
    is not a valid model."""
    path = check_model_file(path)
    if path.suffix.lower() == ".mat":
        return import_seds_mat(path)
    if not path.read_bytes()[:4] == b"PK\x03\x04":  # not even the start of a zip archive
        raise ModelError(
            f"{path} is not a handover_drake model: a model is an .npz archive (a zip file) "
            f"written by `handover-drake train` or model.save(), and this file is "
            f"{_describe(path)}; give such a model, or a SEDS toolbox .mat"
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            names = set(z.files)
            if "header" not in names:
                raise ModelError(
                    f"{path} is not a handover_drake model (no header); was it written by "
                    "model.save()?"
                )
            header_text = str(z["header"][()])
            arrays = {name: z[name] for name in ARRAY_SHAPES if name in names}
    except ModelError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise ModelError(
            f"{path} is corrupt or truncated ({type(exc).__name__}: {exc}); re-train or "
            "re-copy the model file"
        ) from None
    try:
        header = json.loads(header_text)
    except json.JSONDecodeError as exc:
        raise ModelError(f"{path} has a corrupt header ({exc}); re-train the model") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
        raise ModelError(f"{path} is not a handover_drake model file (format {header!r:.60})")
    version = header.get("format_version")
    if not isinstance(version, int) or version < 1:
        raise ModelError(f"{path} has an invalid format_version {version!r}")
    if version > FORMAT_VERSION:
        raise ModelError(
            f"{path} was written in model format {version}, newer than this package reads "
            f"({FORMAT_VERSION}); update handover_drake"
        )
    try:
        d, K = int(header["dim"]), int(header["n_components"])
    except (KeyError, TypeError, ValueError):
        raise ModelError(f"{path} header lacks valid 'dim' and 'n_components'") from None
    for name, default in OPTIONAL_ARRAYS.items():
        if name not in arrays and version < FORMAT_VERSION:
            arrays[name] = default(K, d)
    missing = [n for n in ARRAY_SHAPES if n not in arrays]
    if missing:
        raise ModelError(f"{path} lacks the array(s) {missing}; the file is corrupt")
    sizes = {"K": K, "d": d}
    for name, dims in ARRAY_SHAPES.items():
        want = tuple(sizes[s] for s in dims)
        if arrays[name].shape != want:
            raise ModelError(
                f"{path}: array {name} has shape {arrays[name].shape}, the header says "
                f"{want} (d={d}, K={K}); the file is corrupt"
            )
    try:
        model = GMRDynamicalSystem(**arrays, info=header.get("info") or {})
    except ModelError as exc:
        raise ModelError(f"{path}: {exc}") from None
    except HandoverError as exc:  # pragma: no cover - any other validation message
        raise ModelError(f"{path}: {exc}") from None
    margin = model.stability_margin()
    recorded = header.get("stability_margin")
    if not isinstance(recorded, int | float) or abs(recorded - margin) > _MARGIN_ATOL * max(
        1.0, abs(margin)
    ):
        raise ModelError(
            f"{path}: the recorded stability margin {recorded!r} does not match the gains' "
            f"margin {margin:.6g}; the file was altered or is corrupt"
        )
    if header.get("certified") and not model.is_stable:
        raise ModelError(
            f"{path} claims a certified stable model but its gains are not (margin "
            f"{margin:.3g}, offsets non-zero: {bool(np.any(model.offsets))}); re-train it"
        )
    return model


def load_training_pairs(path) -> tuple[np.ndarray, np.ndarray]:
    """Training pairs ``(X, Y)`` = ``(ξ, V)`` from an ``.npz`` (arrays ``X``, ``Y``) or a CSV.

    A CSV holds one sample per row, the d state columns then the d velocity columns
    (comma-separated; one header row and ``#`` comment lines allowed).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"training data file {path} not found")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                if "header" in z.files and "X" not in z.files:
                    raise DataError(
                        f"{path} is a handover_drake model, not training data; give an .npz "
                        "with arrays X (ξ) and Y (V), or demonstrations with --format"
                    )
                if "X" not in z.files or "Y" not in z.files:
                    raise DataError(
                        f"{path} must hold arrays 'X' (states ξ, N×d) and 'Y' (velocities V, "
                        f"N×d); it has {sorted(z.files)}"
                    )
                return np.asarray(z["X"], float), np.asarray(z["Y"], float)
        except DataError:
            raise
        except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
            raise DataError(f"{path} is not a readable .npz file ({exc})") from None
    if suffix == ".csv":
        lines = [
            ln for ln in path.read_text(errors="replace").splitlines()
            if ln.strip() and not ln.lstrip().startswith("#")
        ]
        if lines:
            try:
                [float(v) for v in lines[0].split(",")]
            except ValueError:
                lines = lines[1:]  # a header row
        try:
            data = np.array([[float(v) for v in ln.split(",")] for ln in lines], dtype=float)
        except ValueError as exc:
            raise DataError(f"{path}: a row is not numeric ({exc}); fix the CSV") from None
        if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] % 2:
            raise DataError(
                f"{path} must have an even number of columns (ξ then V) and at least one row; "
                f"got shape {data.shape}"
            )
        d = data.shape[1] // 2
        return data[:, :d], data[:, d:]
    raise DataError(
        f"{path}: unknown training file type {suffix!r}; give an .npz with X and Y, a CSV of "
        "ξ then V columns, or a demonstration file with --format kth|stl|robottasks|lasa|csv"
    )
