"""The pose DS with mirroring (Algorithm 1, or its continuous blend) and a kinematic rollout.

A model is trained in the TARGET frame on the half-space ``x̂ < 0``: its state is
``ξ = [p̂; e_o]`` (eq. 3) of the current pose expressed in the target frame and its
output ``V̂ = [v̂; ω̂]`` the twist in that frame. :class:`PoseDS` turns world-frame
poses into a world-frame twist:

1. express the current pose in the target frame (``p̂ = R_dᵀ (p - p_d)``, ``R̂ = R_dᵀ R``);
2-4. ``ξ = [p̂; e_o(Q̂, [1, 0, 0, 0])]``;
5-6. ``V̂`` from the model with mirroring about the target's yz-plane, by
   :func:`handover_drake.ds.mirroring.mirrored_field`: ``hard`` is Algorithm 1 exactly
   (``V̂ = M f̂(M ξ)`` where ``x̂ > 0``), ``smooth`` (the default) blends ``f̂(ξ)`` and
   ``M f̂(M ξ)`` across ``|x̂| < δ``, ``off`` uses ``f̂(ξ)`` everywhere;

then rotate to the world (``v = R_d v̂``, ``ω = R_d ω̂``) and scale by the positive
``speed_scale`` (section 4.1: the path and the stability do not change).

Mirroring keeps the certificate (the argument, for both modes, is in
:mod:`handover_drake.ds.mirroring`): ``W`` (eq. 7) decreases on both sides and in the band.

:func:`state_log_density` and :func:`domain_threshold` give the model's domain: a state
whose GMM log-density lies below the 1st percentile of the training states' is outside
what the demonstrations covered, where the GMR extrapolates.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

from handover_drake.ds.gmr import gaussian_log_densities
from handover_drake.ds.mirroring import (
    DEFAULT_BAND,
    blend_weight,
    blend_weight_one,
    folded_state,
    hard_weight,
    mirror_signs,
    mirrored_field,
    mirroring_mode,
)
from handover_drake.errors import HandoverError, ModelError
from handover_drake.geometry import (
    HALF_TURN_TOLERANCE,
    as_unit_quaternions,
    as_vectors,
    express_in_target_frame,
    integrate_pose,
    quaternion_to_rotation_matrix,
    target_frame_state,
)


class PoseDS:
    """World-frame twists from a target-frame GMR model (Algorithm 1).

    ``model`` is a :class:`~handover_drake.ds.gmr.GMRDynamicalSystem` of dimension 6
    (pose: ``ξ = [p̂; e_o]``) or 3 (position only: ``ξ = p̂``, ``ω = 0``).
    ``mirroring``: ``"smooth"`` (default; ``True`` means it), ``"hard"`` (Algorithm 1) or
    ``"off"`` (``False``); ``mirroring_band``: the blend's half-width δ (m).
    """

    def __init__(self, model, mirroring="smooth", speed_scale: float = 1.0,
                 mirroring_band: float = DEFAULT_BAND):
        if getattr(model, "dim", None) not in (3, 6):
            raise ModelError(
                f"PoseDS needs a 6-D (pose) or 3-D (position) model; got dimension "
                f"{getattr(model, 'dim', None)}. Train on ξ = [p̂; e_o] or on p̂."
            )
        self.model = model
        self.mirroring_mode = mirroring_mode(mirroring)
        blend_weight(0.0, mirroring_band)  # checks δ
        self.mirroring_band = float(mirroring_band)
        self.speed_scale = _check_speed_scale(speed_scale)
        self._M_model = mirror_signs(model.dim)

    @property
    def mirroring(self) -> bool:
        """Whether the model is mirrored at all (``hard`` or ``smooth``)."""
        return self.mirroring_mode != "off"

    @property
    def position_only(self) -> bool:
        return self.model.dim == 3

    def raw_state(self, p, Q, p_d, Q_d) -> np.ndarray:
        """``ξ`` of Algorithm 1 steps 1-4 before any mirroring (``p̂`` for a 3-D model)."""
        if self.position_only:
            return express_in_target_frame(p, Q, p_d, Q_d)[0]
        return target_frame_state(p, Q, p_d, Q_d)

    def state(self, p, Q, p_d, Q_d):
        """``(ξ, mirrored)``: the model input of Algorithm 1 steps 1-4 with the state
        mirrored where ``x̂ > 0`` (unless mirroring is off), and whether it was.

        Accepts one pose (``p`` (3,), ``Q`` (4,)) or a batch (``(M, 3)``, ``(M, 4)``); the
        target may be one pose or one per sample.
        """
        xi = self.raw_state(p, Q, p_d, Q_d)
        mirrored = (xi[..., 0] > 0.0) & self.mirroring
        return folded_state(xi, self.mirroring_mode), mirrored

    def mirror_weight(self, p, Q, p_d, Q_d) -> np.ndarray:
        """Weight ``w`` of the reflected field (0: ``f̂(ξ)``, 1: ``M f̂(M ξ)``)."""
        x = self.raw_state(p, Q, p_d, Q_d)[..., 0]
        if self.mirroring_mode == "off":
            return np.zeros_like(x)
        if self.mirroring_mode == "hard":
            return hard_weight(x)
        return blend_weight(x, self.mirroring_band)

    def field(self, xi) -> np.ndarray:
        """``V̂`` of target-frame states ``xi`` ((d,) or (N, d)) with this DS's mirroring."""
        xi = np.asarray(xi, float)
        if xi.ndim == 1:
            return self._field_one(xi)
        return mirrored_field(self.model.predict, xi, self.mirroring_mode,
                              self.mirroring_band)[0]

    def _field_one(self, xi) -> np.ndarray:
        # The control loop's path: one state, the model's fast single-state evaluation.
        mode = self.mirroring_mode
        if mode == "off":
            return self.model.predict_one(xi)
        x = float(xi[0])
        w = (1.0 if x > 0.0 else 0.0) if mode == "hard" else blend_weight_one(
            x, self.mirroring_band)
        if w <= 0.0:
            return self.model.predict_one(xi)
        M = self._M_model
        V_m = self.model.predict_one(xi * M) * M
        if w >= 1.0:
            return V_m
        return (1.0 - w) * self.model.predict_one(xi) + w * V_m

    def _evaluate(self, p, Q, p_d, Q_d):
        xi = self.raw_state(p, Q, p_d, Q_d)
        V = self.field(xi)
        if self.position_only:
            V = np.concatenate([V, np.zeros((*V.shape[:-1], 3))], axis=-1)
        return xi, V

    def twist(self, p, Q, p_d, Q_d):
        """``(v, ω)`` in the WORLD frame (m/s, rad/s) for current and target poses in the world.

        ``Q`` and ``Q_d`` are scalar-first unit quaternions. Batches of poses are accepted.
        """
        p = as_vectors(p, "hand position")
        Q = as_unit_quaternions(Q, "hand quaternion")
        p_d = as_vectors(p_d, "target position")
        Q_d = as_unit_quaternions(Q_d, "target quaternion")
        return self.twist_unchecked(p, Q, p_d, Q_d)

    def twist_unchecked(self, p, Q, p_d, Q_d):
        """:meth:`twist` without its input checks, for a control loop whose poses are
        already validated (finite float arrays, unit quaternions)."""
        if np.ndim(p) == 1 and np.ndim(Q) == 1 and np.ndim(p_d) == 1 and np.ndim(Q_d) == 1:
            V = self.twist_one(p, Q, p_d, Q_d)
            return V[:3], V[3:]
        return self._world_twist(p, Q, p_d, Q_d)[1:]

    def twist_one(self, p, Q, p_d, Q_d) -> np.ndarray:
        """The world twist ``[v; ω]`` (6,) of ONE pose: Algorithm 1 in closed-form floats.

        The control loop's path (no input checks: finite floats, unit quaternions). The
        same steps as the batch path (:meth:`twist`), written out on scalars: the state
        ``ξ`` of :func:`target_frame_state_one`, the mirrored field of
        :meth:`field` (one model evaluation outside the blending band, two inside), and
        ``v = R_d v̂``, ``ω = R_d ω̂`` times ``speed_scale``. Equal to the batch path up
        to rounding (``tests/test_ds_pose.py`` checks 1e-12 on random states).
        """
        R, xi = target_frame_state_one(p, Q, p_d, Q_d, self.position_only)
        V = self._field_one(np.array(xi)).tolist()
        s = self.speed_scale
        vx, vy, vz = V[0], V[1], V[2]
        out = [s * (R[0] * vx + R[1] * vy + R[2] * vz),
               s * (R[3] * vx + R[4] * vy + R[5] * vz),
               s * (R[6] * vx + R[7] * vy + R[8] * vz)]
        if self.position_only:
            out += [0.0, 0.0, 0.0]
        else:
            wx, wy, wz = V[3], V[4], V[5]
            out += [s * (R[0] * wx + R[1] * wy + R[2] * wz),
                    s * (R[3] * wx + R[4] * wy + R[5] * wz),
                    s * (R[6] * wx + R[7] * wy + R[8] * wz)]
        return np.array(out)

    def _world_twist(self, p, Q, p_d, Q_d):
        xi, V = self._evaluate(p, Q, p_d, Q_d)
        R_d = quaternion_to_rotation_matrix(Q_d)
        v = np.einsum("...ij,...j->...i", R_d, V[..., :3]) * self.speed_scale
        w = np.einsum("...ij,...j->...i", R_d, V[..., 3:]) * self.speed_scale
        return xi, v, w

    def __call__(self, p, Q, p_d, Q_d) -> np.ndarray:
        """The world-frame twist ``V = [v; ω]`` as one array."""
        v, w = self.twist(p, Q, p_d, Q_d)
        return np.concatenate([v, w], axis=-1)


def target_frame_state_one(p, Q, p_d, Q_d, position_only: bool = False):
    """``(R_d, ξ)`` of ONE pose in closed-form floats (Algorithm 1 steps 1-4, eq. 3, 31).

    ``R_d`` is the target's rotation matrix row by row (9 floats, as
    :func:`~handover_drake.geometry.quaternion_to_rotation_matrix`), ``ξ`` the list
    ``[p̂; e_o]`` (``p̂`` alone if ``position_only``) with ``p̂ = R_dᵀ (p − p_d)``,
    ``Q̂ = Q_d⁻¹ ⊗ Q`` (eq. 25-26) and ``e_o`` its vector part on the hemisphere
    ``η̂ ≥ 0`` (at a half turn the first non-zero component of ``ε̂`` made positive, as
    :func:`~handover_drake.geometry.canonical_hemisphere`). The same values as
    :func:`~handover_drake.geometry.target_frame_state` up to rounding.
    """
    px, py, pz = p.tolist() if isinstance(p, np.ndarray) else p
    tx, ty, tz = p_d.tolist() if isinstance(p_d, np.ndarray) else p_d
    w, x, y, z = Q.tolist() if isinstance(Q, np.ndarray) else Q
    wd, xd, yd, zd = Q_d.tolist() if isinstance(Q_d, np.ndarray) else Q_d
    s = 2.0 / (wd * wd + xd * xd + yd * yd + zd * zd)
    xx, yy, zz = s * xd * xd, s * yd * yd, s * zd * zd
    xy, xz, yz = s * xd * yd, s * xd * zd, s * yd * zd
    wx, wy, wz = s * wd * xd, s * wd * yd, s * wd * zd
    R = (1.0 - (yy + zz), xy - wz, xz + wy,
         xy + wz, 1.0 - (xx + zz), yz - wx,
         xz - wy, yz + wx, 1.0 - (xx + yy))
    dx, dy, dz = px - tx, py - ty, pz - tz
    xi = [R[0] * dx + R[3] * dy + R[6] * dz,
          R[1] * dx + R[4] * dy + R[7] * dz,
          R[2] * dx + R[5] * dy + R[8] * dz]
    if position_only:
        return R, xi
    # Q̂ = Q_d⁻¹ ⊗ Q (eq. 25, 26); e_o(Q̂, [1, 0, 0, 0]) is its vector part (eq. 31).
    eta = wd * w + xd * x + yd * y + zd * z
    ex = wd * x - w * xd - yd * z + zd * y
    ey = wd * y - w * yd - zd * x + xd * z
    ez = wd * z - w * zd - xd * y + yd * x
    if abs(eta) > HALF_TURN_TOLERANCE:
        negative = eta < 0.0
    else:
        first = next((c for c in (ex, ey, ez) if abs(c) > HALF_TURN_TOLERANCE), 0.0)
        negative = first < 0.0
    if negative:
        ex, ey, ez = -ex, -ey, -ez
    xi += [ex, ey, ez]
    return R, xi


def state_log_density(model, X) -> np.ndarray:
    """``log Σ_k π^k P(ξ; μ^k, Σ^k)``: the GMM log-density of states ``X`` (N, d) (eq. 4's
    mixture over the state), the measure of how well the demonstrations covered ``ξ``."""
    X = model._check_states(X)
    logp = gaussian_log_densities(X, model.means, model._chol_inv, model._log_det)
    return logsumexp(logp + np.log(model.priors), axis=1)


#: Where a model file records its domain threshold (``model.info``).
DOMAIN_INFO_KEY = "domain_log_density_p1"


def domain_threshold(model, X_train=None, percentile: float = 1.0, n_samples: int = 20000,
                     seed: int = 0) -> float:
    """The log-density below which a state is outside the model's domain.

    The ``percentile``-th percentile of the training states' GMM log-density: from
    ``X_train`` when given, else the value the model file records
    (``model.info["domain_log_density_p1"]``, written by the training preset), else
    estimated from ``n_samples`` states drawn from the mixture itself (which EM fitted
    to the training states).
    """
    if X_train is not None:
        return float(np.percentile(state_log_density(model, X_train), percentile))
    if percentile == 1.0 and DOMAIN_INFO_KEY in getattr(model, "info", {}):
        return float(model.info[DOMAIN_INFO_KEY])
    rng = np.random.default_rng(seed)
    counts = rng.multinomial(int(n_samples), model.priors)
    samples = [rng.multivariate_normal(model.means[k], model.covariances[k], size=c)
               for k, c in enumerate(counts) if c]
    return float(np.percentile(state_log_density(model, np.vstack(samples)), percentile))


def outside_domain(pose_ds: PoseDS, xi, threshold: float | None = None) -> np.ndarray:
    """Per state ``xi`` (N, d, unmirrored target-frame states): True where the state the
    half-space model evaluates (mirrored where ``x̂ > 0``) has a GMM log-density below the
    domain threshold."""
    xi = np.atleast_2d(np.asarray(xi, float))
    if threshold is None:
        threshold = domain_threshold(pose_ds.model)
    return state_log_density(pose_ds.model, folded_state(xi, pose_ds.mirroring_mode)) < threshold


def _check_speed_scale(s) -> float:
    s = float(s)
    if not (np.isfinite(s) and s > 0.0):
        raise HandoverError(f"speed_scale must be a positive number; got {s}")
    return s


@dataclass
class Rollout:
    """A sampled kinematic trajectory of the pose DS.

    ``t (T,)``, ``p (T, 3)``, ``Q (T, 4)``, ``V (T, 6)`` (world frame, the twist applied
    from each sample to the next; the last one is the twist at the final pose),
    ``target_p (T, 3)``, ``target_Q (T, 4)``, ``xi (T, d)`` (the state ξ before mirroring).
    For a batch of M starts every array has an extra axis after T: ``p (T, M, 3)``.
    ``converged`` is whether ``‖ξ‖ ≤ tol`` was reached (per start for a batch; None
    without ``tol``).
    """

    t: np.ndarray
    p: np.ndarray
    Q: np.ndarray
    V: np.ndarray
    target_p: np.ndarray
    target_Q: np.ndarray
    xi: np.ndarray
    converged: np.ndarray | bool | None = None


def rollout(
    pose_ds: PoseDS,
    p0,
    Q0,
    target,
    dt: float = 0.01,
    duration: float = 10.0,
    tol: float | None = None,
) -> Rollout:
    """Integrate the pose DS from ``(p0, Q0)`` toward ``target`` (fixed or moving).

    ``target`` is a tuple ``(p_d, Q_d)`` or a callable ``t -> (p_d, Q_d)``. Positions are
    integrated by explicit Euler, orientations by the exponential map (on the unit
    sphere). ``p0`` (3,) / ``Q0`` (4,) for one start or ``(M, 3)`` / ``(M, 4)`` for M starts
    at once (vectorised). With ``tol`` the rollout stops early once ``‖ξ‖ ≤ tol`` for
    every start.
    """
    if not isinstance(pose_ds, PoseDS):
        raise HandoverError("rollout needs a PoseDS; wrap the model: PoseDS(model)")
    if not (np.isfinite(dt) and dt > 0 and np.isfinite(duration) and duration >= 0):
        raise HandoverError(f"dt must be > 0 and duration ≥ 0; got dt={dt}, duration={duration}")
    p = as_vectors(p0, "initial position").copy()
    Q = as_unit_quaternions(Q0, "initial quaternion").copy()
    if p.shape[:-1] != Q.shape[:-1]:
        raise HandoverError(f"p0 {p.shape} and Q0 {Q.shape} must hold the same number of poses")
    target_fn: Callable = target if callable(target) else _fixed_target(target)
    n_steps = round(duration / dt)
    ts, ps, qs, vs, tps, tqs, xis = [], [], [], [], [], [], []
    converged = None
    for i in range(n_steps + 1):
        t = i * dt
        p_d, Q_d = target_fn(t)
        p_d = as_vectors(p_d, "target position")
        Q_d = as_unit_quaternions(Q_d, "target quaternion")
        xi, v, w = pose_ds._world_twist(p, Q, p_d, Q_d)
        V = np.concatenate([v, w], axis=-1)
        ts.append(t)
        ps.append(p)
        qs.append(Q)
        vs.append(V)
        tps.append(np.broadcast_to(p_d, p.shape))
        tqs.append(np.broadcast_to(Q_d, Q.shape))
        xis.append(xi)
        if tol is not None:
            converged = np.linalg.norm(xi, axis=-1) <= tol
            if np.all(converged):
                break
        if i < n_steps:
            p, Q = integrate_pose(p, Q, V, dt)
    if converged is not None and converged.ndim == 0:
        converged = bool(converged)
    return Rollout(
        t=np.asarray(ts),
        p=np.stack(ps),
        Q=np.stack(qs),
        V=np.stack(vs),
        target_p=np.stack(tps),
        target_Q=np.stack(tqs),
        xi=np.stack(xis),
        converged=converged,
    )


def _fixed_target(target):
    try:
        p_d, Q_d = target
    except (TypeError, ValueError):
        raise HandoverError(
            "target must be a (p_d, Q_d) tuple or a callable t -> (p_d, Q_d)"
        ) from None
    p_d = as_vectors(p_d, "target position")
    Q_d = as_unit_quaternions(Q_d, "target quaternion")
    return lambda t: (p_d, Q_d)


def integrate_state(model, x0, dt: float = 0.01, duration: float = 10.0, tol: float | None = None):
    """Integrate ``ξ̇ = f̂(ξ)`` (eq. 4) in the model's own state space by explicit Euler.

    For models that are not poses (e.g. 2-D LASA-style shapes). ``x0`` is ``(d,)`` or
    ``(M, d)``. Returns ``(t (T,), X (T, d) or (T, M, d))``; with ``tol`` it stops once
    ``‖ξ‖ ≤ tol`` for every start.
    """
    if not (np.isfinite(dt) and dt > 0 and np.isfinite(duration) and duration >= 0):
        raise HandoverError(f"dt must be > 0 and duration ≥ 0; got dt={dt}, duration={duration}")
    x = np.array(x0, dtype=float)
    single = x.ndim == 1
    x = np.atleast_2d(x)
    if x.shape[1] != model.dim or not np.all(np.isfinite(x)):
        raise ModelError(
            f"x0 must be finite with {model.dim} entries per state; got shape {np.shape(x0)}"
        )
    n_steps = round(duration / dt)
    out = [x]
    for _ in range(n_steps):
        if tol is not None and np.all(np.linalg.norm(x, axis=1) <= tol):
            break
        x = x + dt * model.predict(x)
        out.append(x)
    X = np.stack(out)
    t = dt * np.arange(len(X))
    return t, (X[:, 0] if single else X)
