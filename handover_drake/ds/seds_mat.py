"""Models in the layout of the original SEDS MATLAB toolbox (``.mat`` via scipy).

The toolbox stores a Gaussian mixture over the joint data ``[ξ; V]`` as ``Priors``
(1×K), ``Mu`` (2d×K) and ``Sigma`` (2d×2d×K); its GMR gives ``A^k = Σ_Vξ^k (Σ_ξ^k)⁻¹``
and ``b^k = μ_V^k - A^k μ_ξ^k``. :func:`export_seds_mat` writes exactly those three
variables (plus ``A``, the gains as d×d×K, and ``handover_drake_header``, a JSON
string, which the toolbox ignores) so a round trip through the file is exact;
:func:`import_seds_mat` reads a toolbox file with or without the extras.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from handover_drake.ds.gmr import GMRDynamicalSystem
from handover_drake.errors import ModelError
from handover_drake.fileio import atomic_path

#: Relative tolerance for ``A`` in a file agreeing with ``Σ_Vξ Σ_ξ⁻¹``.
_GAIN_RTOL = 1e-8


def export_seds_mat(model: GMRDynamicalSystem, path) -> Path:
    """Write ``model`` as a SEDS toolbox ``.mat`` (``Priors``, ``Mu``, ``Sigma``), atomically."""
    from scipy.io import savemat

    path = Path(path)
    header = {
        "format": "handover_drake.seds_mat",
        "dim": model.dim,
        "n_components": model.n_components,
        "method": model.info.get("method"),
        "stability_margin": model.stability_margin(),
    }
    content = {
        "Priors": model.priors[None, :],
        "Mu": model.joint_means().T,
        "Sigma": np.transpose(model.joint_covariances(), (1, 2, 0)),
        "A": np.transpose(model.gains, (1, 2, 0)),
        "P": model.metric,  # the Lyapunov metric the gains are certified in (I by default)
        "handover_drake_header": json.dumps(header),
    }
    with atomic_path(path, suffix=".mat") as tmp, open(tmp, "wb") as f:
        savemat(f, content, do_compression=True, oned_as="row")
    return path


def import_seds_mat(path) -> GMRDynamicalSystem:
    """Read a SEDS toolbox ``.mat`` model (``Priors`` 1×K, ``Mu`` 2d×K, ``Sigma`` 2d×2d×K).

    Gains are ``Σ_Vξ Σ_ξ⁻¹`` (or the file's ``A`` when it agrees with that); offsets
    ``b = μ_V - A μ_ξ`` are kept unless they vanish to rounding (a SEDS model: ``b = 0``).
    """
    from scipy.io import loadmat

    path = Path(path)
    if not path.is_file():
        raise ModelError(f"SEDS .mat file {path} not found")
    try:
        content = loadmat(path)
    except Exception as exc:  # scipy raises a variety of errors for bad files
        raise ModelError(f"{path} is not a readable .mat file ({exc}); re-export it") from None
    missing = [k for k in ("Priors", "Mu", "Sigma") if k not in content]
    if missing:
        raise ModelError(
            f"{path} lacks the SEDS variable(s) {missing}; a SEDS toolbox model has Priors "
            "(1×K), Mu (2d×K) and Sigma (2d×2d×K)"
        )
    priors = np.asarray(content["Priors"], dtype=float).reshape(-1)
    Mu = np.asarray(content["Mu"], dtype=float)
    Sigma = np.asarray(content["Sigma"], dtype=float)
    K = priors.size
    if Sigma.ndim == 2 and K == 1:
        Sigma = Sigma[:, :, None]
    if Mu.ndim == 1 and K == 1:
        Mu = Mu[:, None]
    if Mu.ndim != 2 or Mu.shape[1] != K or Mu.shape[0] % 2:
        raise ModelError(f"{path}: Mu must be 2d×K with K = {K}; got {Mu.shape}")
    D = Mu.shape[0]
    d = D // 2
    if Sigma.shape != (D, D, K):
        raise ModelError(f"{path}: Sigma must be {D}×{D}×{K}; got {Sigma.shape}")
    if not (np.all(np.isfinite(priors)) and np.all(np.isfinite(Mu)) and np.all(np.isfinite(Sigma))):
        raise ModelError(f"{path} contains NaN or inf; the model is corrupt")
    if abs(priors.sum() - 1.0) > 1e-6:
        raise ModelError(f"{path}: Priors sum to {priors.sum():.6g}, not 1")
    sig = np.transpose(Sigma, (2, 0, 1))
    mu = Mu.T
    cov, cross, cov_v = sig[:, :d, :d], sig[:, d:, :d], sig[:, d:, d:]
    try:
        gains = np.linalg.solve(cov, np.swapaxes(cross, 1, 2)).transpose(0, 2, 1)
    except np.linalg.LinAlgError:
        raise ModelError(f"{path}: a Σ_ξ block is singular; the model is corrupt") from None
    if "A" in content:
        A = np.asarray(content["A"], dtype=float)
        if A.ndim == 2 and K == 1:
            A = A[:, :, None]
        if A.shape == (d, d, K):
            A = np.transpose(A, (2, 0, 1))
            scale = max(1.0, float(np.abs(gains).max()))
            if np.abs(A - gains).max() <= _GAIN_RTOL * scale:
                gains = A
    mu_x, mu_v = mu[:, :d], mu[:, d:]
    offsets = mu_v - np.einsum("kij,kj->ki", gains, mu_x)
    tol = 1e-9 * max(1.0, float(np.abs(mu_v).max()), float(np.abs(mu_x).max()))
    if np.abs(offsets).max() <= tol:
        offsets = np.zeros_like(offsets)
    info = {"method": "seds_mat", "source": str(path)}
    if "handover_drake_header" in content:
        try:
            header = json.loads(str(np.asarray(content["handover_drake_header"]).reshape(-1)[0]))
            info["method"] = header.get("method") or "seds_mat"
        except (ValueError, IndexError):
            pass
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
