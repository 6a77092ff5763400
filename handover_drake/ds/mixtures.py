"""Gaussian mixtures of the learners: EM, the gating's ξ-mixture, K by BIC, and the
completion of a stable model's joint Gaussians ``[ξ; V]``."""

from __future__ import annotations

import warnings

import numpy as np
from threadpoolctl import threadpool_limits

from handover_drake.ds.gmr import LOG_2PI, GMRDynamicalSystem, one_blas_thread
from handover_drake.ds.pairs import check_training_data, min_samples
from handover_drake.errors import DataError, SolverError

#: Candidate numbers of components of :func:`select_n_components` (BIC).
BIC_COMPONENTS = (1, 2, 3, 4, 5, 6, 8)

#: Responsibility models (``gating``): EM on ``[ξ; V]``, on ``ξ``, on ξ and the direction
#: of motion.
GATINGS = ("joint", "state", "direction")

#: The gatings ``gating="auto"`` chooses among.
AUTO_GATINGS = ("joint", "state")

#: Pairs per block of the residual covariances of :func:`complete_joint_gaussian`.
RESIDUAL_BLOCK = 1 << 17

#: Weight of the direction features of ``gating="direction"`` relative to the states' spread.
DIRECTION_WEIGHT = 1.0


def seed_integer(seed) -> int:
    """An integer seed from an int or a :class:`numpy.random.Generator` (drawn from it)."""
    if isinstance(seed, np.random.Generator):
        return int(seed.integers(2**31 - 1))
    return int(seed) % (2**32)


# ---------------------------------------------------------------------------
# scikit-learn's EM (the unconstrained GMR and K by BIC)
# ---------------------------------------------------------------------------


def fit_joint_gmm(X, Y, n_components: int, seed=0, reg_covar: float = 1e-6, max_iter=200):
    """EM on the joint data ``[ξ; V]`` (full covariances, floor ``reg_covar``).

    Returns the fitted :class:`sklearn.mixture.GaussianMixture`.
    """
    return fit_sklearn_mixture(np.concatenate([X, Y], axis=1), n_components, seed, reg_covar,
                               max_iter)


def fit_sklearn_mixture(Z, n_components: int, seed, reg_covar: float, max_iter: int):
    """scikit-learn's EM on ``Z`` (N, D): full covariances, k-means start, one BLAS thread."""
    # lazy import: scikit-learn is slow to import and only this EM needs it
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture

    gmm = GaussianMixture(
        n_components=int(n_components),
        covariance_type="full",
        reg_covar=reg_covar,
        max_iter=max_iter,
        n_init=1,
        init_params="kmeans",
        random_state=np.random.RandomState(seed_integer(seed)),
    )
    try:
        # One BLAS thread: EM's products are small, so more threads only add
        # synchronisation and compete with the other processes of a small machine.
        with warnings.catch_warnings(), threadpool_limits(limits=1):
            warnings.simplefilter("ignore", ConvergenceWarning)
            gmm.fit(Z)
    except ValueError as exc:
        raise DataError(
            f"EM for {n_components} components failed ({exc}); use fewer components, more "
            "samples, or raise reg_covar"
        ) from None
    return gmm


def state_marginal(gmm, d):
    """``(priors, means, covariances)`` of the ξ-marginal (the first ``d`` coordinates) of
    a scikit-learn mixture over ``[ξ; V]``."""
    priors = np.asarray(gmm.weights_, float)
    priors = priors / priors.sum()
    return priors, gmm.means_[:, :d].copy(), gmm.covariances_[:, :d, :d].copy()


def select_n_components(X, Y, candidates=BIC_COMPONENTS, seed=0, reg_covar=1e-6):
    """Pick K by the BIC of the joint EM mixture over ``candidates``; returns (K, {K: BIC})."""
    X, Y = check_training_data(X, Y)
    N, d = X.shape
    usable = [int(k) for k in candidates if min_samples(k, d) <= N]
    if not usable:
        raise DataError(
            f"{N} samples are too few for any of the candidate K {tuple(candidates)} in {d}-D; "
            "give more samples"
        )
    Z = np.concatenate([X, Y], axis=1)
    bics = {}
    for k in usable:
        bics[k] = float(fit_joint_gmm(X, Y, k, seed=seed, reg_covar=reg_covar).bic(Z))
    return min(bics, key=bics.get), bics


# ---------------------------------------------------------------------------
# Batched EM (the gating of the stable learners)
# ---------------------------------------------------------------------------


def kmeans_labels(Z, n_components: int, rng, n_lloyd: int) -> np.ndarray:
    """Cluster labels (N,) of ``Z`` by k-means++ seeding (from ``rng``) and ``n_lloyd``
    Lloyd iterations: the start of :func:`gaussian_mixture_em`."""
    N, D = Z.shape
    K = int(n_components)
    centers = np.empty((K, D))
    centers[0] = Z[rng.integers(N)]
    d2 = np.sum((Z - centers[0]) ** 2, axis=1)
    for k in range(1, K):
        tot = d2.sum()
        i = rng.choice(N, p=d2 / tot) if tot > 0 else rng.integers(N)
        centers[k] = Z[i]
        d2 = np.minimum(d2, np.sum((Z - centers[k]) ** 2, axis=1))
    zz = np.sum(Z * Z, axis=1)
    for _ in range(n_lloyd):
        dist = zz[:, None] - 2.0 * Z @ centers.T + np.sum(centers * centers, axis=1)[None]
        lab = np.argmin(dist, axis=1)
        for k in range(K):
            sel = lab == k
            if sel.any():
                centers[k] = Z[sel].mean(axis=0)
    return lab


def gaussian_mixture_em(Z, n_components: int, seed=0, reg_covar: float = 1e-6,
                        max_iter: int = 100, tol: float = 1e-4, n_lloyd: int = 10):
    """EM for a full-covariance Gaussian mixture on ``Z`` (N, D), batched over components.

    Initialisation: k-means++ seeding (seeded) and ``n_lloyd`` Lloyd iterations
    (:func:`kmeans_labels`); then EM until the mean log-likelihood improves by less than
    ``tol``. Covariances get ``reg_covar I`` added (as scikit-learn's ``reg_covar``).
    Deterministic for a seed; every step is one batched operation over the K components
    (scikit-learn loops over them, which dominates at the sizes used here). Returns
    ``(weights (K,), means (K, D), covariances (K, D, D))``.
    """
    Z = np.asarray(Z, float)
    N, D = Z.shape
    K = int(n_components)
    if N < K:
        raise DataError(f"{N} samples are too few for {K} Gaussian components")
    rng = np.random.default_rng(seed_integer(seed))
    lab = kmeans_labels(Z, K, rng, n_lloyd)
    resp = np.zeros((N, K))
    resp[np.arange(N), lab] = 1.0
    eye = np.eye(D)
    prev = -np.inf
    with one_blas_thread():
        for _ in range(max_iter):
            nk = resp.sum(axis=0) + 10.0 * np.finfo(float).eps
            weights = nk / N
            means = (resp.T @ Z) / nk[:, None]
            diff = Z[None, :, :] - means[:, None, :]  # (K, N, D)
            wd = diff * resp.T[:, :, None]
            cov = np.swapaxes(wd, 1, 2) @ diff / nk[:, None, None] + reg_covar * eye
            L = np.linalg.cholesky(cov)
            y = np.linalg.solve(L, np.swapaxes(diff, 1, 2))  # (K, D, N)
            logdet = 2.0 * np.log(np.diagonal(L, axis1=1, axis2=2)).sum(axis=1)
            logp = (np.log(weights) - 0.5 * (D * LOG_2PI + logdet))[:, None] - 0.5 * np.sum(
                y * y, axis=1)
            mx = logp.max(axis=0)
            lse = mx + np.log(np.exp(logp - mx).sum(axis=0))
            resp = np.exp(logp - lse).T
            ll = float(lse.mean())
            if ll - prev < tol:
                break
            prev = ll
        nk = resp.sum(axis=0) + 10.0 * np.finfo(float).eps
        means = (resp.T @ Z) / nk[:, None]
        diff = Z[None, :, :] - means[:, None, :]
        cov = np.swapaxes(diff * resp.T[:, :, None], 1, 2) @ diff / nk[:, None, None] \
            + reg_covar * eye
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    return nk / nk.sum(), means, cov


def direction_features(X, Y, weight: float = DIRECTION_WEIGHT):
    """``[ξ, w · s · V/‖V‖]`` with ``s`` the states' RMS spread: positions and the direction
    of motion, so that one cluster does not mix opposite directions through the same place."""
    nv = np.linalg.norm(Y, axis=1, keepdims=True)
    spread = float(np.sqrt(np.mean(np.sum((X - X.mean(axis=0)) ** 2, axis=1))))
    U = np.where(nv > 1e-12 * max(float(nv.max()), 1e-300), Y / np.maximum(nv, 1e-300), 0.0)
    return np.concatenate([X, weight * spread * U], axis=1)


def fit_gating(X, Y, n_components: int, gating: str = "joint", seed=0, reg_covar=1e-6):
    """The ξ-mixture ``(priors, means, covariances)`` whose responsibilities ``h^k(ξ)`` weight
    the gains: the ξ-marginal of EM on ``[ξ; V]`` (``"joint"``), EM on ``ξ`` (``"state"``)
    or on ξ with the direction of motion (``"direction"``, :func:`direction_features`)."""
    d = X.shape[1]
    if gating == "joint":
        Z = np.concatenate([X, Y], axis=1)
    elif gating == "state":
        Z = X
    elif gating == "direction":
        Z = direction_features(X, Y)
    else:
        raise SolverError(f"gating must be one of {GATINGS}; got {gating!r}")
    try:
        w, mu, cov = gaussian_mixture_em(Z, n_components, seed=seed, reg_covar=reg_covar)
    except np.linalg.LinAlgError:
        raise DataError(
            f"EM for {n_components} components failed (a singular covariance); use fewer "
            "components, more samples, or raise reg_covar") from None
    return w, mu[:, :d].copy(), cov[:, :d, :d].copy()


def complete_joint_gaussian(priors, means, covariances, gains, X, Y, floor: float = 1e-6,
                            metric=None):
    """A stable model whose joint Gaussians ``[ξ; V]`` are a valid SEDS mixture.

    ``μ_V^k = A^k μ_ξ^k`` (so ``b^k = 0``), ``Σ_Vξ^k = A^k Σ_ξ^k`` and
    ``Σ_V^k = A^k Σ_ξ^k A^kᵀ + R^k`` with ``R^k`` the responsibility-weighted
    covariance of the residuals plus ``floor I`` (positive definite, so every joint
    covariance is positive definite and GMR gives back exactly ``A^k`` and ``b^k = 0``).
    """
    d = means.shape[1]
    tmp = GMRDynamicalSystem(priors, means, covariances, gains)
    h = tmp.responsibilities(X)
    r = tmp.predict(X) - Y
    w = h.sum(axis=0) + 1e-300
    if len(X) <= RESIDUAL_BLOCK:
        R = np.einsum("nk,ni,nj->kij", h, r, r)
    else:  # per component, a product over blocks (einsum's loop is slow at this size)
        R = np.zeros((len(priors), d, d))
        for a in range(0, len(X), RESIDUAL_BLOCK):
            hb, rb = h[a : a + RESIDUAL_BLOCK], r[a : a + RESIDUAL_BLOCK]
            R += np.stack([(rb * hb[:, k : k + 1]).T @ rb for k in range(len(priors))])
    R = R / w[:, None, None]
    R = 0.5 * (R + np.swapaxes(R, 1, 2)) + floor * np.eye(d)
    AS = gains @ covariances
    return GMRDynamicalSystem(
        priors,
        means,
        covariances,
        gains,
        velocity_means=np.einsum("kij,kj->ki", gains, means),
        cross_covariances=AS,
        velocity_covariances=AS @ np.swapaxes(gains, 1, 2) + R,
        metric=metric,
    )
