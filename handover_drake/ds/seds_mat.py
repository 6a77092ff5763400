"""Models in the layout of the original SEDS MATLAB toolbox (``.mat`` via scipy).

The toolbox stores a Gaussian mixture over the joint data ``[ξ; V]`` as ``Priors``
(1×K), ``Mu`` (2d×K) and ``Sigma`` (2d×2d×K); its GMR gives ``A^k = Σ_Vξ^k (Σ_ξ^k)⁻¹``
and ``b^k = μ_V^k - A^k μ_ξ^k``. :func:`export_seds_mat` writes exactly those three
variables (plus ``A``, the gains as d×d×K, ``b``, the offsets as d×K, ``P``, the metric,
and ``handover_drake_header``, a JSON string, which the toolbox ignores, and ``att``, the
target, when the model has one) so a round trip through the file gives back the stored
numbers themselves; :func:`import_seds_mat` reads a toolbox file with or
without the extras, wrapped in a struct or not, and drops components of zero prior.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.io import loadmat, savemat

from handover_drake.ds.gmr import GMRDynamicalSystem, regression_gains, regression_offsets
from handover_drake.ds.model_format import model_header
from handover_drake.errors import ModelError
from handover_drake.fileio import atomic_path, json_default

#: Relative tolerance for ``A`` in a file agreeing with ``Σ_Vξ Σ_ξ⁻¹``.
_GAIN_RTOL = 1e-8


def export_seds_mat(model: GMRDynamicalSystem, path) -> Path:
    """Write ``model`` as a SEDS toolbox ``.mat`` (``Priors``, ``Mu``, ``Sigma``), atomically."""
    path = Path(path)
    # The model's whole header, its information (selection, ε, certificate) included, so a
    # round trip through the .mat keeps what the .npz holds.
    header = {**model_header(model), "format": "handover_drake.seds_mat"}
    content = {
        "Priors": model.priors[None, :],
        "Mu": model.joint_means().T,
        "Sigma": np.transpose(model.joint_covariances(), (1, 2, 0)),
        "A": np.transpose(model.gains, (1, 2, 0)),
        "b": model.offsets.T,
        "P": model.metric,  # the Lyapunov metric the gains are certified in (I by default)
        "handover_drake_header": json.dumps(header, default=json_default, allow_nan=True),
    }
    target = model.info.get("target")
    if target is not None and len(target) == model.dim:
        content["att"] = np.asarray(target, float)[:, None]
    with atomic_path(path, suffix=".mat") as tmp, open(tmp, "wb") as f:
        savemat(f, content, do_compression=True, oned_as="row")
    return path


#: A component whose prior is at most this (relative to the largest) carries no weight: a
#: SEDS solve can drive a prior to exactly 0 (or 1e-21); it is dropped on import.
ZERO_PRIOR = 1e-12


def _variables(content: dict) -> dict:
    """The model's variables: top-level ``Priors``/``Mu``/``Sigma`` (and ``att``, ``A``), or
    the fields of a MATLAB struct holding them (e.g. ``structGMM``, ``model``)."""
    top = {k: v for k, v in content.items() if not k.startswith("__")}
    if all(k in top for k in ("Priors", "Mu", "Sigma")):
        return top
    for name, value in top.items():
        names = getattr(getattr(value, "dtype", None), "names", None)
        if names and {"Priors", "Mu", "Sigma"} <= set(names) and value.size >= 1:
            inner = value.reshape(-1)[0]
            found = {k: inner[k] for k in names}
            for k in ("att", "A", "A_k", "b_k"):  # beside the struct
                if k not in found and k in top:
                    found[k] = top[k]
            found["_struct"] = name
            return found
    return top


def _seds_arrays(path, var):
    """``Priors`` (K,), ``Mu`` (2d, K) and ``Sigma`` (2d, 2d, K) of a SEDS toolbox model,
    checked (shapes, finite, priors non-negative summing to 1); raise ModelError."""
    try:
        priors = np.asarray(var["Priors"], dtype=float).reshape(-1)
        Mu = np.asarray(var["Mu"], dtype=float)
        Sigma = np.asarray(var["Sigma"], dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{path}: Priors, Mu and Sigma must be numeric arrays") from None
    K = priors.size
    if Sigma.ndim == 2 and K == 1:
        Sigma = Sigma[:, :, None]
    if Mu.ndim == 1 and K == 1:
        Mu = Mu[:, None]
    if Mu.ndim != 2 or Mu.shape[1] != K or Mu.shape[0] % 2:
        raise ModelError(f"{path}: Mu must be 2d×K with K = {K}; got {Mu.shape}")
    D = Mu.shape[0]
    if Sigma.shape != (D, D, K):
        raise ModelError(f"{path}: Sigma must be {D}×{D}×{K}; got {Sigma.shape}")
    if not (np.all(np.isfinite(priors)) and np.all(np.isfinite(Mu)) and np.all(np.isfinite(Sigma))):
        raise ModelError(f"{path} contains NaN or inf; the model is corrupt")
    if np.any(priors < 0) or priors.max(initial=0.0) <= 0:
        raise ModelError(f"{path}: Priors must be non-negative with one positive; got {priors}")
    if abs(priors.sum() - 1.0) > 1e-6:
        raise ModelError(f"{path}: Priors sum to {priors.sum():.6g}, not 1")
    return priors, Mu, Sigma


def _at_target(path, att, frame, gains, mu_x, offsets, info, notes):
    """The means and offsets for the file's target ``att``: kept in the target frame
    (``ξ = x - att``) or moved into world coordinates; ``info`` and ``notes`` say which."""
    d = mu_x.shape[1]
    att_v = np.asarray(att, dtype=float).reshape(-1)
    if att_v.shape != (d,) or not np.all(np.isfinite(att_v)):
        raise ModelError(f"{path}: att must be {d} finite numbers (the target); got "
                         f"shape {np.shape(att)}")
    info["target"] = att_v.tolist()
    if frame == "world":
        notes.append("in world coordinates: predict(x) = the toolbox's GMR(x - att)")
        return mu_x + att_v, offsets - np.einsum("kij,j->ki", gains, att_v)
    notes.append(f"target att = {[round(float(v), 6) for v in att_v]}: the state is "
                 "ξ = x - att")
    return mu_x, offsets


def import_seds_mat(path, frame: str = "target") -> GMRDynamicalSystem:
    """Read a SEDS toolbox ``.mat`` model (``Priors`` 1×K or K×1, ``Mu`` 2d×K, ``Sigma``
    2d×2d×K), also when wrapped in a MATLAB struct (``structGMM``).

    Gains are ``Σ_Vξ Σ_ξ⁻¹`` and offsets ``b = μ_V - A μ_ξ`` (or the file's own ``A`` and
    ``b``, as this package writes them, when they agree with those: then the numbers read
    are the numbers written); offsets are kept unless they vanish to rounding (a SEDS
    model: ``b = 0``).
    Components of zero prior (at most :data:`ZERO_PRIOR` of the largest; SEDS solves
    produce them) are dropped and the others renormalised; ``info["dropped_components"]``
    lists them and ``info["notes"]`` says so.

    ``att`` (the attractor, as ds-opt saves it) is the target: the toolbox evaluates
    ``GMR(x - att)``, so the model's state is ``ξ = x - att``, as in this package, and
    ``info["target"]`` records ``att``. With ``frame="world"`` the model is returned in the
    coordinates of ``x`` instead (means moved by ``att``, offsets ``b = -A att``), so that
    ``predict(x)`` is the toolbox's ``ds_seds(x)``.
    """
    if frame not in ("target", "world"):
        raise ModelError(f"frame must be 'target' or 'world'; got {frame!r}")
    path = Path(path)
    if path.is_dir():
        raise ModelError(f"{path} is a folder; give a SEDS .mat model file")
    if not path.is_file():
        raise ModelError(f"SEDS .mat file {path} not found")
    try:
        content = loadmat(path)
    except Exception as exc:  # scipy raises a variety of errors for bad files
        raise ModelError(f"{path} is not a readable .mat file ({exc}); re-export it") from None
    var = _variables(content)
    if "A_k" in var and "b_k" in var:
        return _import_lpv_ds(path, var, frame)
    missing = [k for k in ("Priors", "Mu", "Sigma") if k not in var]
    if missing:
        raise ModelError(
            f"{path} lacks the SEDS variable(s) {missing}; a SEDS toolbox model has Priors "
            "(1×K), Mu (2d×K) and Sigma (2d×2d×K), at the top level or in one struct"
        )
    priors, Mu, Sigma = _seds_arrays(path, var)
    K, d = priors.size, Mu.shape[0] // 2
    keep = priors > ZERO_PRIOR * priors.max()
    dropped = [int(k) for k in np.flatnonzero(~keep)]
    notes = []
    if dropped:
        notes.append(
            f"dropped {len(dropped)} of {K} components of zero prior (indices {dropped}, "
            f"priors {[float(priors[k]) for k in dropped]}); the others were renormalised")
    A_file = _stored_gains(var, d, K)
    b_file = _stored_offsets(var, d, K)
    if dropped:  # renormalise only then: the priors read are otherwise those written
        priors, Mu, Sigma = priors[keep] / priors[keep].sum(), Mu[:, keep], Sigma[:, :, keep]
    if A_file is not None:
        A_file = A_file[keep]
    if b_file is not None:
        b_file = b_file[keep]
    sig = np.transpose(Sigma, (2, 0, 1))
    mu = Mu.T
    cov, cross, cov_v = sig[:, :d, :d], sig[:, d:, :d], sig[:, d:, d:]
    try:
        gains = regression_gains(cov, cross)
    except np.linalg.LinAlgError:
        raise ModelError(f"{path}: a Σ_ξ block is singular; the model is corrupt") from None
    if A_file is not None:
        scale = max(1.0, float(np.abs(gains).max()))
        if np.abs(A_file - gains).max() <= _GAIN_RTOL * scale:
            gains = A_file
    mu_x, mu_v = mu[:, :d], mu[:, d:]
    offsets = regression_offsets(gains, mu_x, mu_v)
    tol = 1e-9 * max(1.0, float(np.abs(mu_v).max()), float(np.abs(mu_x).max()))
    if b_file is not None and np.abs(b_file - offsets).max() <= tol:
        offsets = b_file
    if np.abs(offsets).max() <= tol:
        offsets = np.zeros_like(offsets)
    info = {"method": "seds_mat", "source": str(path)}
    if "_struct" in var:
        info["struct"] = var["_struct"]
        notes.append(f"read from the struct {var['_struct']!r}")
    if "att" in var:
        mu_x, offsets = _at_target(path, var["att"], frame, gains, mu_x, offsets, info, notes)
    if dropped:
        info["dropped_components"] = dropped
    header = _header(content)
    if header.get("info"):
        info = {**header["info"], **{k: v for k, v in info.items() if k != "method"}}
        notes.append("the model's information (selection, ε, certificate) read back from the "
                     "file's handover_drake_header")
    else:
        notes.append("a file without a handover_drake_header: the model's selection, ε and "
                     "certificate are not in it (only Priors, Mu, Sigma and what is beside them)")
    info["method"] = header.get("method") or info.get("method", "seds_mat")
    if notes:
        info["notes"] = notes
    metric = None
    if "P" in content:
        metric = np.asarray(content["P"], dtype=float)
        if metric.shape != (d, d):
            raise ModelError(f"{path}: P must be {d}×{d} (the Lyapunov metric); got "
                             f"{metric.shape}")
    return GMRDynamicalSystem(
        priors,
        mu_x,
        cov,
        gains,
        offsets,
        velocity_means=mu_v,
        cross_covariances=cross,
        velocity_covariances=cov_v,
        metric=metric,
        info=info,
    )


def _header(content: dict) -> dict:
    """The file's ``handover_drake_header`` (JSON), or ``{}`` if it has none or a broken one."""
    if "handover_drake_header" not in content:
        return {}
    try:
        header = json.loads(str(np.asarray(content["handover_drake_header"]).reshape(-1)[0]))
    except (ValueError, IndexError):
        return {}
    return header if isinstance(header, dict) else {}


def _stored_gains(var: dict, d: int, K: int):
    """The file's own gains ``A`` (d×d×K) as (K, d, d), or None if absent or misshapen."""
    if "A" not in var:
        return None
    A = np.asarray(var["A"], dtype=float)
    if A.ndim == 2 and K == 1:
        A = A[:, :, None]
    return np.transpose(A, (2, 0, 1)) if A.shape == (d, d, K) else None


def _stored_offsets(var: dict, d: int, K: int):
    """The file's own offsets ``b`` (d×K) as (K, d), or None if absent or misshapen."""
    if "b" not in var:
        return None
    b = np.asarray(var["b"], dtype=float)
    if b.ndim == 1 and K == 1:
        b = b[:, None]
    return b.T.copy() if b.shape == (d, K) else None


def _import_lpv_ds(path: Path, var: dict, frame: str) -> GMRDynamicalSystem:
    """An LPV-DS file of ds-opt: a GMM over the state (``ds_gmm``: ``Priors``, ``Mu`` d×K,
    ``Sigma`` d×d×K), ``A_k`` (d×d×K), ``b_k`` (d×K) and ``att``; its DS is
    ``f(x) = Σ_k γ_k(x) (A_k x + b_k)`` (``lpv_ds.m``), the same form as eq. 4. In the
    target frame ``ξ = x - att`` the means move by ``-att`` and ``b_k`` becomes
    ``b_k + A_k att`` (0 for a DS with its attractor at ``att``)."""
    try:
        priors = np.asarray(var["Priors"], dtype=float).reshape(-1)
        Mu = np.asarray(var["Mu"], dtype=float)
        Sigma = np.asarray(var["Sigma"], dtype=float)
        A = np.asarray(var["A_k"], dtype=float)
        b = np.asarray(var["b_k"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise ModelError(f"{path}: an LPV-DS file needs ds_gmm (Priors, Mu, Sigma), A_k and "
                         "b_k as numeric arrays") from None
    K = priors.size
    if Mu.ndim == 1:
        Mu = Mu[:, None]
    d = Mu.shape[0]
    if Sigma.ndim == 2:
        Sigma = Sigma[:, :, None]
    if A.ndim == 2:
        A = A[:, :, None]
    if b.ndim == 1:
        b = b[:, None]
    want = {"Mu": (d, K), "Sigma": (d, d, K), "A_k": (d, d, K), "b_k": (d, K)}
    for name, arr in (("Mu", Mu), ("Sigma", Sigma), ("A_k", A), ("b_k", b)):
        if arr.shape != want[name]:
            raise ModelError(f"{path}: {name} must be {'×'.join(map(str, want[name]))}; got "
                             f"{'×'.join(map(str, arr.shape))}")
    if not np.all(np.isfinite(priors)) or np.any(priors < 0) or priors.max(initial=0) <= 0:
        raise ModelError(f"{path}: Priors must be non-negative with one positive; got {priors}")
    keep = priors > ZERO_PRIOR * priors.max()
    notes = [f"an LPV-DS model (ds_gmm, A_k, b_k) of ds-opt, K = {int(keep.sum())}"]
    if abs(priors.sum() - 1.0) > 1e-6:  # γ_k(x) is normalised: the scale does not matter
        notes.append(f"Priors summed to {priors.sum():.6g}; normalised (the LPV-DS "
                     "weights γ_k(x) do not depend on their scale)")
    dropped = [int(k) for k in np.flatnonzero(~keep)]
    if dropped:
        notes.append(f"dropped {len(dropped)} of {K} components of zero prior (indices "
                     f"{dropped}); the others were renormalised")
    priors = priors[keep] / priors[keep].sum()
    means, covs = Mu.T[keep], np.transpose(Sigma, (2, 0, 1))[keep]
    gains, offsets = np.transpose(A, (2, 0, 1))[keep], b.T[keep]
    info = {"method": "lpv_ds_mat", "source": str(path)}
    if "att" in var:
        att = np.asarray(var["att"], dtype=float).reshape(-1)
        if att.shape != (d,) or not np.all(np.isfinite(att)):
            raise ModelError(f"{path}: att must be {d} finite numbers (the target)")
        info["target"] = att.tolist()
        if frame == "target":
            means = means - att
            offsets = offsets + np.einsum("kij,j->ki", gains, att)
            notes.append(f"target att = {[round(float(v), 6) for v in att]}: the state is "
                         "ξ = x - att")
    tol = 1e-9 * max(1.0, float(np.abs(b).max(initial=0.0)))
    if np.abs(offsets).max() <= tol:
        offsets = np.zeros_like(offsets)
    if dropped:
        info["dropped_components"] = dropped
    info["notes"] = notes
    return GMRDynamicalSystem(priors, means, covs, gains, offsets, info=info)
