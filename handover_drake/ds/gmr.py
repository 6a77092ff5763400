"""The GMR dynamical system of eq. 4: ``V = f̂(ξ) = Σ_k h^k(ξ) (A^k ξ + b^k)``.

A Gaussian mixture over the state ``ξ`` (priors ``π^k``, means ``μ_ξ^k``,
covariances ``Σ_ξ^k``) weights one linear field ``A^k ξ + b^k`` per component.
A stable model (Theorem 1) has ``b^k = 0`` and ``A^k + A^kᵀ ≺ 0``; with a learned
Lyapunov metric ``P`` (:attr:`GMRDynamicalSystem.metric`, ``W = ½ ξᵀ P ξ``) the
condition is ``A^kᵀ P + P A^k ≺ 0`` (see :mod:`handover_drake.ds.stability`).

The responsibilities ``h^k(ξ)`` are computed in log space (log-sum-exp), so a
state far from every Gaussian (``‖ξ‖ = 10⁴``) gets finite, correct weights:
the component with the largest log-density wins, no ``0 / 0``.

Besides the ξ-marginal and the gains, a model keeps the velocity part of the
joint Gaussian of each component (``μ_V^k``, ``Σ_Vξ^k``, ``Σ_V^k``), so that it is
a complete SEDS Gaussian mixture over ``[ξ; V]`` and can be exported to the
SEDS MATLAB toolbox (:mod:`handover_drake.ds.seds_mat`). For a learned model
``Σ_Vξ^k = A^k Σ_ξ^k`` and ``μ_V^k = A^k μ_ξ^k``.
"""

from __future__ import annotations

import functools

import numpy as np
from threadpoolctl import ThreadpoolController

from handover_drake.ds.model_format import save_model
from handover_drake.ds.stability import stability_margin
from handover_drake.errors import ModelError

LOG_2PI = float(np.log(2.0 * np.pi))

#: Log-responsibilities more than this far below the largest are clipped before exp():
#: exp(-200) ≈ 1e-87 keeps every product with it a normal float (arithmetic on subnormal
#: numbers is slow) and is negligible against the largest weight, 1.
LOG_WEIGHT_FLOOR = -200.0

#: States per block of the batch path (its work arrays then stay in the CPU cache).
_BLOCK = 2048


@functools.cache
def _blas_controller():
    return ThreadpoolController()


def one_blas_thread():
    """Context limiting BLAS to one thread (threadpoolctl): for many small products,
    where threads only cost time (more so on a busy machine)."""
    return _blas_controller().limit(limits=1, user_api="blas")


def _as_array(a, name: str, shape: tuple) -> np.ndarray:
    arr = np.array(a, dtype=float)
    if arr.shape != shape:
        raise ModelError(f"model array {name} must have shape {shape}; got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"model array {name} contains NaN or inf; the model is corrupt")
    return arr


def gaussian_log_densities(X, means, cholesky_inverses, log_determinants) -> np.ndarray:
    """``log P(ξ; μ^k, Σ^k)`` of eq. 4 for every sample and component, shape ``(N, K)``.

    ``cholesky_inverses[k]`` is ``L_k⁻¹`` with ``Σ^k = L_k L_kᵀ``; ``log_determinants[k]``
    is ``log det Σ^k``.
    """
    X = np.asarray(X, dtype=float)
    d = X.shape[1]
    out = np.empty((X.shape[0], means.shape[0]))
    for k in range(means.shape[0]):
        y = (X - means[k]) @ cholesky_inverses[k].T
        out[:, k] = np.einsum("ij,ij->i", y, y)
    out *= -0.5
    out -= 0.5 * (d * LOG_2PI + log_determinants)
    return out


def shifted_log_weights(logits, axis: int = -1) -> np.ndarray:
    """The log-space kernel of the responsibilities ``h^k(ξ)`` (eq. 4), in place.

    ``logits`` are ``log π^k + log P(ξ; μ^k, Σ^k)`` along ``axis``; they are shifted so the
    largest is 0 and clipped at :data:`LOG_WEIGHT_FLOOR`, so ``exp`` of them are the
    responsibilities up to their sum (the log-sum-exp trick: finite for any finite ξ, the
    component with the largest log-density wins, no ``0 / 0``). Every responsibility of the
    package goes through here: :meth:`GMRDynamicalSystem.predict`,
    :meth:`~GMRDynamicalSystem.predict_one`, :func:`log_responsibilities` and the SEDS
    objective (:class:`handover_drake.ds.seds.SedsObjective`).
    """
    if logits.ndim == 1:  # one state (predict_one): a scalar maximum is quicker
        logits -= logits.max()
    else:
        logits -= logits.max(axis=axis, keepdims=True)
    return np.maximum(logits, LOG_WEIGHT_FLOOR, out=logits)


def log_responsibilities(log_weighted_densities) -> np.ndarray:
    """``log h^k(ξ)`` (eq. 4) from ``log π^k + log P(ξ; μ^k, Σ^k)`` (N, K), by log-sum-exp."""
    a = shifted_log_weights(np.array(log_weighted_densities, dtype=float), axis=1)
    return a - np.log(np.exp(a).sum(axis=1, keepdims=True))


def regression_gains(covariances, cross_covariances) -> np.ndarray:
    """GMR's gains ``A^k = Σ_Vξ^k (Σ_ξ^k)⁻¹`` (eq. 4 of a joint Gaussian over ``[ξ; V]``)
    from ``Σ_ξ^k`` (K, d, d) and ``Σ_Vξ^k`` (K, d, d); raises ``LinAlgError`` if a
    ``Σ_ξ^k`` is singular."""
    return np.linalg.solve(covariances, np.swapaxes(cross_covariances, 1, 2)).transpose(0, 2, 1)


def regression_offsets(gains, means, velocity_means) -> np.ndarray:
    """GMR's offsets ``b^k = μ_V^k - A^k μ_ξ^k`` (eq. 4 of a joint Gaussian), (K, d)."""
    return velocity_means - np.einsum("kij,kj->ki", gains, means)


class GMRDynamicalSystem:
    """A Gaussian-mixture dynamical system ``V = Σ_k h^k(ξ) (A^k ξ + b^k)`` (eq. 4).

    Parameters
    ----------
    priors : (K,) positive, summing to 1 (``π^k``).
    means : (K, d) ``μ_ξ^k``.
    covariances : (K, d, d) symmetric positive definite ``Σ_ξ^k``.
    gains : (K, d, d) ``A^k``.
    offsets : (K, d) ``b^k``; zero (the default) for a stable model (eq. 5).
    velocity_means, cross_covariances, velocity_covariances : optional velocity part of the
        joint Gaussian, ``μ_V^k`` (K, d), ``Σ_Vξ^k`` (K, d, d), ``Σ_V^k`` (K, d, d). Defaults:
        ``A^k μ_ξ^k + b^k``, ``A^k Σ_ξ^k`` and ``A^k Σ_ξ^k A^kᵀ + 10⁻⁶ I``.
    metric : (d, d) symmetric positive definite ``P`` of the Lyapunov function
        ``W = ½ ξᵀ P ξ`` the gains are certified in (default the identity, Theorem 1's ``W``).
    info : dict of metadata (method, solver, objective, training summary, ...).

    Units and frames are those of the training data; the pose DS is trained in the
    target frame (``ξ = [p̂; e_o]`` in m and unit-quaternion vector part, ``V = [v̂; ω̂]``
    in m/s and rad/s).
    """

    def __init__(
        self,
        priors,
        means,
        covariances,
        gains,
        offsets=None,
        *,
        velocity_means=None,
        cross_covariances=None,
        velocity_covariances=None,
        metric=None,
        info: dict | None = None,
    ):
        means = np.array(means, dtype=float)
        if means.ndim != 2 or means.shape[0] < 1 or means.shape[1] < 1:
            raise ModelError(f"means must have shape (K, d) with K, d ≥ 1; got {means.shape}")
        K, d = means.shape
        self.priors = _as_array(priors, "priors", (K,))
        self.means = _as_array(means, "means", (K, d))
        self.covariances = _as_array(covariances, "covariances", (K, d, d))
        self.gains = _as_array(gains, "gains", (K, d, d))
        self.offsets = (
            np.zeros((K, d)) if offsets is None else _as_array(offsets, "offsets", (K, d))
        )
        if np.any(self.priors <= 0.0) or abs(self.priors.sum() - 1.0) > 1e-6:
            raise ModelError(
                f"priors must be positive and sum to 1; got {self.priors} (sum "
                f"{self.priors.sum():.6g})"
            )
        if not np.allclose(self.covariances, np.swapaxes(self.covariances, 1, 2), atol=1e-10):
            raise ModelError("covariances must be symmetric; the model is corrupt")
        try:
            chol = np.linalg.cholesky(self.covariances)
        except np.linalg.LinAlgError:
            raise ModelError(
                "a covariance Σ_ξ^k is not positive definite; the model is corrupt "
                "(re-train it, or raise the covariance floor reg_covar)"
            ) from None
        if velocity_means is None:
            velocity_means = np.einsum("kij,kj->ki", self.gains, self.means) + self.offsets
        if cross_covariances is None:
            cross_covariances = self.gains @ self.covariances
        if velocity_covariances is None:
            velocity_covariances = (
                self.gains @ self.covariances @ np.swapaxes(self.gains, 1, 2) + 1e-6 * np.eye(d)
            )
        self.velocity_means = _as_array(velocity_means, "velocity_means", (K, d))
        self.cross_covariances = _as_array(cross_covariances, "cross_covariances", (K, d, d))
        self.velocity_covariances = _as_array(
            velocity_covariances, "velocity_covariances", (K, d, d)
        )
        self.metric = np.eye(d) if metric is None else _as_array(metric, "metric", (d, d))
        tol = 1e-12 * max(1.0, float(np.abs(self.metric).max()))
        if not np.allclose(self.metric, self.metric.T, atol=tol):
            raise ModelError("the Lyapunov metric P must be symmetric; the model is corrupt")
        self.metric = 0.5 * (self.metric + self.metric.T)
        if np.linalg.eigvalsh(self.metric).min() <= 0.0:
            raise ModelError(
                "the Lyapunov metric P must be positive definite; the model is corrupt")
        self.info = dict(info or {})
        self._precompute(chol)

    # -- precomputation for the fast paths ---------------------------------

    def _precompute(self, chol: np.ndarray) -> None:
        K, d = self.means.shape
        eye = np.eye(d)
        self._chol_inv = np.stack([np.linalg.solve(chol[k], eye) for k in range(K)])
        self._log_det = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
        # log π^k - ½ (d log 2π + log det Σ^k): the state-independent part of log(π^k P^k)
        self._log_const = np.log(self.priors) - 0.5 * (d * LOG_2PI + self._log_det)
        # One matrix for both paths: rows [L_1⁻¹/√2; …; L_K⁻¹/√2; A^1; …; A^K], so that
        # ‖rows_k ξ - shift_k‖² = ½ (ξ - μ^k)ᵀ Σ^k⁻¹ (ξ - μ^k).
        half = np.sqrt(0.5) * self._chol_inv
        self._stack = np.ascontiguousarray(
            np.concatenate([half.reshape(K * d, d), self.gains.reshape(K * d, d)])
        )
        self._stack_shift = np.einsum("kij,kj->ki", half, self.means).reshape(K * d)
        self._has_offsets = bool(np.any(self.offsets != 0.0))
        # Scratch buffers and views of the single-state path.
        self._buf = np.empty(2 * K * d)
        self._buf_y = self._buf[: K * d]
        self._buf_ax = self._buf[K * d :].reshape(K, d)
        self._y = np.empty(K * d)
        self._y3 = self._y.reshape(K, d)
        self._logits = np.empty(K)

    # -- basic properties ----------------------------------------------------

    @property
    def dim(self) -> int:
        """State dimension d."""
        return self.means.shape[1]

    @property
    def n_components(self) -> int:
        """Number of Gaussian components K."""
        return self.means.shape[0]

    def __repr__(self) -> str:
        return (
            f"GMRDynamicalSystem(dim={self.dim}, n_components={self.n_components}, "
            f"method={self.info.get('method')!r}, margin={self.stability_margin():.3g})"
        )

    # -- evaluation ----------------------------------------------------------

    def _check_states(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2 or X.shape[1] != self.dim:
            raise ModelError(
                f"states must have shape (N, {self.dim}) for this {self.dim}-D model; got "
                f"{np.shape(X)}. Check that the model matches the data (position-only vs pose)."
            )
        if not np.all(np.isfinite(X)):
            raise ModelError("states contain NaN or inf; repair the input before predicting")
        return X

    def log_responsibilities(self, X) -> np.ndarray:
        """``log h^k(ξ)`` for states ``X`` (N, d); shape (N, K), finite for any finite ξ."""
        X = self._check_states(X)
        logp = gaussian_log_densities(X, self.means, self._chol_inv, self._log_det)
        logp += np.log(self.priors)
        return log_responsibilities(logp)

    def responsibilities(self, X) -> np.ndarray:
        """``h^k(ξ) = π^k P^k(ξ) / Σ_i π^i P^i(ξ)`` (eq. 4), shape (N, K), rows summing to 1."""
        return np.exp(self.log_responsibilities(X))

    def predict(self, X) -> np.ndarray:
        """Velocities ``V = f̂(ξ)`` (eq. 4) of states ``X`` (N, d); shape (N, d)."""
        X = self._check_states(X)
        if X.shape[0] <= _BLOCK:
            return self._predict_block(X)
        V = np.empty_like(X)
        with one_blas_thread():  # small products: threads only cost time, more so if busy
            for s in range(0, X.shape[0], _BLOCK):  # blocks that stay in the cache
                V[s : s + _BLOCK] = self._predict_block(X[s : s + _BLOCK])
        return V

    def _predict_block(self, X) -> np.ndarray:
        N, K, d = X.shape[0], self.n_components, self.dim
        # One product for all components, component-major so that every reduction runs
        # over contiguous rows: R = [L_k⁻¹ ξ_n ; A^k ξ_n], shape (2 K d, N).
        R = self._stack @ X.T
        y = R[: K * d]
        y -= self._stack_shift[:, None]
        np.multiply(y, y, out=y)
        logits = np.subtract(self._log_const[:, None], y.reshape(K, d, N).sum(axis=1))
        h = np.exp(shifted_log_weights(logits, axis=0), out=logits)
        h /= h.sum(axis=0, keepdims=True)
        AX = R[K * d :].reshape(K, d, N)
        AX *= h[:, None, :]
        V = AX.sum(axis=0).T
        if self._has_offsets:
            V += h.T @ self.offsets
        return V

    def predict_one(self, x) -> np.ndarray:
        """``f̂(ξ)`` (eq. 4) of one state ``x`` (d,) - the fast path for control loops.

        Same value as ``predict(x[None])[0]`` up to rounding. Skips input validation
        (pass a finite float array of shape (d,)). Uses scratch buffers of the model, so
        one model must not be evaluated from several threads at once; the returned
        array is new.
        """
        np.dot(self._stack, x, out=self._buf)
        y = np.subtract(self._buf_y, self._stack_shift, out=self._y)
        np.multiply(y, y, out=y)
        w = np.add.reduce(self._y3, axis=1, out=self._logits)
        np.subtract(self._log_const, w, out=w)  # log π^k P^k(ξ)
        np.exp(shifted_log_weights(w), out=w)
        v = np.dot(w, self._buf_ax)
        if self._has_offsets:
            v += np.dot(w, self.offsets)
        v /= w.sum()
        return v

    __call__ = predict

    # -- stability ----------------------------------------------------------

    def stability_margin(self) -> float:
        """The least ``λ`` with ``A^kᵀP + PA^k ⪯ 2λP`` for all k (``P`` = :attr:`metric`).

        ``max_k λ_max(sym(P^½ A^k P^-½))``; with ``P = I`` it is ``max_k λ_max((A^k + A^kᵀ)/2)``
        of conditions (5)-(6). Negative means every component decreases ``W = ½ ξᵀ P ξ``:
        ``Ẇ ≤ margin · ξᵀ P ξ``. (Condition (5), ``b^k = 0``, is checked separately by
        :attr:`is_stable`.)
        """
        return stability_margin(self.gains, self.metric)

    @property
    def is_stable(self) -> bool:
        """True if Theorem 1 certifies the model: every ``b^k = 0`` and the margin is < 0."""
        return (not self._has_offsets) and self.stability_margin() < 0.0

    # -- the joint Gaussian ----------------------------------------------------

    def joint_means(self) -> np.ndarray:
        """Means ``μ^k = [μ_ξ^k; μ_V^k]`` of the joint mixture, shape (K, 2d)."""
        return np.concatenate([self.means, self.velocity_means], axis=1)

    def joint_covariances(self) -> np.ndarray:
        """Covariances ``Σ^k = [[Σ_ξ, Σ_ξV], [Σ_Vξ, Σ_V]]`` of the joint mixture, (K, 2d, 2d)."""
        top = np.concatenate([self.covariances, np.swapaxes(self.cross_covariances, 1, 2)], 2)
        bottom = np.concatenate([self.cross_covariances, self.velocity_covariances], 2)
        return np.concatenate([top, bottom], axis=1)

    # -- files -------------------------------------------------------------------

    def save(self, path) -> None:
        """Write the model to ``path`` (compressed ``.npz`` + JSON header), atomically."""
        save_model(self, path)
