"""The pose DS with mirroring (Algorithm 1) and a kinematic rollout.

A model is trained in the TARGET frame on the half-space ``x̂ < 0``: its state is
``ξ = [p̂; e_o]`` (eq. 3) of the current pose expressed in the target frame and its
output ``V̂ = [v̂; ω̂]`` the twist in that frame. :class:`PoseDS` turns world-frame
poses into a world-frame twist:

1. express the current pose in the target frame (``p̂ = R_dᵀ (p - p_d)``, ``R̂ = R_dᵀ R``);
2. if ``x̂ > 0`` (and mirroring is on) mirror the pose about the target's yz-plane
   (eq. 12 for the position, eq. 14 / 12 for the columns of ``R̂``);
3-4. ``ξ = [p̂; e_o(Q̂, [1, 0, 0, 0])]``;
5. ``V̂ = f̂(ξ)`` (eq. 4);
6. if mirrored, mirror ``V̂`` back (eq. 15, 16);

then rotate to the world (``v = R_d v̂``, ``ω = R_d ω̂``) and scale by the positive
``speed_scale`` (section 4.1: the path and the stability do not change).

Mirroring keeps the certificate: with ``M`` the (involutive) mirror map of the
state, ``ξᵀ M f̂(M ξ) = (M ξ)ᵀ f̂(M ξ) < 0``, so ``W`` (eq. 7) decreases on both sides.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from handover_drake.errors import HandoverError, ModelError
from handover_drake.geometry import (
    IDENTITY_QUATERNION,
    as_unit_quaternions,
    as_vectors,
    express_in_target_frame,
    integrate_pose,
    mirror_quaternion,
    mirror_twist,
    pose_error,
    quaternion_to_rotation_matrix,
    reflect_polar,
)

_ZERO3 = np.zeros(3)

# Mirroring about the target's yz-plane is linear: sign patterns taken from geometry
# (eq. 12 for p̂, eq. 14 for the quaternion's vector part, eq. 15-16 for V̂).
_MIRROR_P = reflect_polar(np.ones(3))
_MIRROR_Q = mirror_quaternion(np.ones(4))
_MIRROR_V = mirror_twist(np.ones(6))


class PoseDS:
    """World-frame twists from a target-frame GMR model (Algorithm 1).

    ``model`` is a :class:`~handover_drake.ds.gmr.GMRDynamicalSystem` of dimension 6
    (pose: ``ξ = [p̂; e_o]``) or 3 (position only: ``ξ = p̂``, ``ω = 0``).
    """

    def __init__(self, model, mirroring: bool = True, speed_scale: float = 1.0):
        if getattr(model, "dim", None) not in (3, 6):
            raise ModelError(
                f"PoseDS needs a 6-D (pose) or 3-D (position) model; got dimension "
                f"{getattr(model, 'dim', None)}. Train on ξ = [p̂; e_o] or on p̂."
            )
        self.model = model
        self.mirroring = bool(mirroring)
        self.speed_scale = _check_speed_scale(speed_scale)

    @property
    def position_only(self) -> bool:
        return self.model.dim == 3

    def state(self, p, Q, p_d, Q_d):
        """``(ξ, mirrored)``: the model input of Algorithm 1 steps 1-4 and whether it mirrored.

        Accepts one pose (``p`` (3,), ``Q`` (4,)) or a batch (``(M, 3)``, ``(M, 4)``); the
        target may be one pose or one per sample.
        """
        p_hat, q_hat = express_in_target_frame(p, Q, p_d, Q_d)
        mirrored = (p_hat[..., 0] > 0.0) & self.mirroring
        if np.any(mirrored):  # = geometry.mirror_pose(p_hat, q_hat) where mirrored
            p_hat = np.where(mirrored[..., None], p_hat * _MIRROR_P, p_hat)
            q_hat = np.where(mirrored[..., None], q_hat * _MIRROR_Q, q_hat)
        if self.position_only:
            return p_hat, mirrored
        return pose_error(p_hat, q_hat, _ZERO3, IDENTITY_QUATERNION), mirrored

    def target_frame_twist(self, p, Q, p_d, Q_d) -> np.ndarray:
        """``V̂`` in the target frame after step 6 (un-mirrored), before ``speed_scale``."""
        return self._evaluate(p, Q, p_d, Q_d)[1]

    def _evaluate(self, p, Q, p_d, Q_d):
        xi, mirrored = self.state(p, Q, p_d, Q_d)
        if xi.ndim == 1:
            V = self.model.predict_one(xi)
        else:
            V = self.model.predict(xi)
        if self.position_only:
            V = np.concatenate([V, np.zeros((*V.shape[:-1], 3))], axis=-1)
        if np.any(mirrored):  # = geometry.mirror_twist(V) where mirrored
            V = np.where(np.asarray(mirrored)[..., None], V * _MIRROR_V, V)
        return xi, V

    def twist(self, p, Q, p_d, Q_d):
        """``(v, ω)`` in the WORLD frame (m/s, rad/s) for current and target poses in the world.

        ``Q`` and ``Q_d`` are scalar-first unit quaternions. Batches of poses are accepted.
        """
        p = as_vectors(p, "hand position")
        Q = as_unit_quaternions(Q, "hand quaternion", tol=1e-6)
        p_d = as_vectors(p_d, "target position")
        Q_d = as_unit_quaternions(Q_d, "target quaternion", tol=1e-6)
        return self.twist_unchecked(p, Q, p_d, Q_d)

    def twist_unchecked(self, p, Q, p_d, Q_d):
        """:meth:`twist` without its input checks, for a control loop whose poses are
        already validated (finite float arrays, unit quaternions)."""
        return self._world_twist(p, Q, p_d, Q_d)[1:]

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
    ``target_p (T, 3)``, ``target_Q (T, 4)``, ``xi (T, d)`` (the model state).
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
    Q = as_unit_quaternions(Q0, "initial quaternion", tol=1e-6).copy()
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
        Q_d = as_unit_quaternions(Q_d, "target quaternion", tol=1e-6)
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
    Q_d = as_unit_quaternions(Q_d, "target quaternion", tol=1e-6)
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
