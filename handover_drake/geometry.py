"""Pose geometry of the paper: unit quaternions, the DS state, reflections, twists.

Pure numpy (plus scipy's rotation conversions), vectorised over any number of
leading sample axes: a quaternion array has shape ``(..., 4)``, a position or a
vector ``(..., 3)``, a rotation matrix ``(..., 3, 3)``.

Conventions (as the paper and Drake's ``Quaternion(w, x, y, z)``):

* quaternions are **scalar-first**, ``Q = [η, ε]`` with ``η`` the scalar part;
* a twist is ``V = [v; ω]`` (linear first, the paper's order, eq. 2), with both
  vectors expressed in the same frame as the poses they came from;
* the error quaternion is taken on the hemisphere ``Δη ≥ 0``: ``Q`` and ``-Q``
  are the same rotation and give the same orientation error.

Equation numbers refer to the paper (docs/concepts/paper-to-systems.md): appendix eq. 21-33,
section 2 eq. 3, section 3 eq. 12-16, Algorithm 1 and section 4.1.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.spatial.transform import Rotation

from handover_drake.errors import HandoverError

#: The package's one unit-quaternion tolerance: a quaternion whose norm differs from 1 by
#: at most this much is renormalised, beyond it rejected (recorded files are rounded to a
#: few digits; a wrong column order or unit is off by far more).
UNIT_QUATERNION_TOLERANCE = 1e-2

#: Normal of the target frame's yz-plane, the mirroring plane of section 3.
YZ_PLANE_NORMAL = np.array([1.0, 0.0, 0.0])

IDENTITY_QUATERNION = np.array([1.0, 0.0, 0.0, 0.0])


# ---------------------------------------------------------------------------
# Input validation
# ---------------------------------------------------------------------------


def as_vectors(x, name: str = "vector", dim: int = 3) -> np.ndarray:
    """Return ``x`` as a finite float array of shape ``(..., dim)``; raise otherwise."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 0 or a.shape[-1] != dim:
        raise HandoverError(
            f"{name} must have shape (..., {dim}); got shape {a.shape}. "
            f"Pass an array whose last axis has {dim} entries."
        )
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise HandoverError(
            f"{name} contains a non-finite value (NaN or inf) at index {tuple(bad.tolist())}; "
            "remove or repair that sample."
        )
    return a


def as_unit_quaternions(Q, name: str = "quaternion") -> np.ndarray:
    """Return ``Q`` as a finite ``(..., 4)`` array of unit quaternions (scalar-first).

    A quaternion whose norm differs from 1 by more than :data:`UNIT_QUATERNION_TOLERANCE`
    is rejected with :class:`HandoverError`; those within it are renormalised.
    """
    tol = UNIT_QUATERNION_TOLERANCE
    q = as_vectors(Q, name=name, dim=4)
    norms = np.linalg.norm(q, axis=-1)
    bad = np.abs(norms - 1.0) > tol
    if np.any(bad):
        idx = np.argwhere(np.atleast_1d(bad))[0]
        n = float(np.atleast_1d(norms)[tuple(idx)])
        where = f" at sample {tuple(idx.tolist())}" if np.ndim(norms) else ""
        raise HandoverError(
            f"{name} is not a unit quaternion{where}: |Q| = {n:.6g} (tolerance {tol:g}). "
            "Quaternions must be unit length and scalar-first (w, x, y, z); "
            "normalise them, or check the column order."
        )
    return q / norms[..., None]


def as_rotation_matrices(R, name: str = "rotation matrix", tol: float = 1e-6) -> np.ndarray:
    """Return ``R`` as a finite ``(..., 3, 3)`` proper rotation array; raise otherwise."""
    r = np.asarray(R, dtype=float)
    if r.ndim < 2 or r.shape[-2:] != (3, 3):
        raise HandoverError(f"{name} must have shape (..., 3, 3); got shape {r.shape}.")
    if not np.all(np.isfinite(r)):
        raise HandoverError(f"{name} contains a non-finite value (NaN or inf).")
    err = np.abs(np.swapaxes(r, -1, -2) @ r - np.eye(3)).max()
    if err > tol or np.any(np.linalg.det(r) < 0):
        raise HandoverError(
            f"{name} is not a proper rotation (RᵀR = I off by {err:.2g}, or det R < 0)."
        )
    return r


# ---------------------------------------------------------------------------
# Quaternion algebra (appendix)
# ---------------------------------------------------------------------------


def skew(v) -> np.ndarray:
    """Skew-symmetric matrix ``v̂`` with ``v̂ u = v × u``; shape ``(..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def quaternion_inverse(Q) -> np.ndarray:
    """Inverse of a unit quaternion, ``Q⁻¹ = [η, -ε]`` (eq. 25)."""
    q = np.array(Q, dtype=float)
    q[..., 1:] *= -1.0
    return q


def quaternion_product(Q1, Q2) -> np.ndarray:
    """Quaternion composition ``Q1 * Q2``, the rotation ``R1 R2`` (eq. 26)."""
    q1 = np.asarray(Q1, dtype=float)
    q2 = np.asarray(Q2, dtype=float)
    if q1.ndim == 1 and q2.ndim == 1:
        w1, x1, y1, z1 = q1.tolist()
        w2, x2, y2, z2 = q2.tolist()
        return np.array(
            [
                w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                w1 * x2 + w2 * x1 + y1 * z2 - z1 * y2,
                w1 * y2 + w2 * y1 + z1 * x2 - x1 * z2,
                w1 * z2 + w2 * z1 + x1 * y2 - y1 * x2,
            ]
        )
    eta1, eps1 = q1[..., :1], q1[..., 1:]
    eta2, eps2 = q2[..., :1], q2[..., 1:]
    eta = eta1 * eta2 - np.sum(eps1 * eps2, axis=-1, keepdims=True)
    eps = eta1 * eps2 + eta2 * eps1 + np.cross(eps1, eps2)
    return np.concatenate([eta, eps], axis=-1)


#: |η| below which a quaternion counts as a half-turn, where ``η ≥ 0`` does not decide the sign.
HALF_TURN_TOLERANCE = 1e-12


def _hemisphere_sign(eta, eps) -> np.ndarray:
    """+1 or -1 per sample, making ``η ≥ 0``; at a half turn (η ≈ 0) the first
    non-zero component of ``ε`` is made positive, so ``Q`` and ``-Q`` always agree."""
    eta = np.asarray(eta, float)[..., 0]
    eps = np.asarray(eps, float)
    if eps.ndim == 1:
        e = float(eta)
        if abs(e) > HALF_TURN_TOLERANCE:
            return np.array([1.0 if e > 0.0 else -1.0])
        first = next((c for c in eps.tolist() if abs(c) > HALF_TURN_TOLERANCE), 0.0)
        return np.array([-1.0 if first < 0.0 else 1.0])
    nonzero = np.abs(eps) > HALF_TURN_TOLERANCE
    first = np.take_along_axis(eps, np.argmax(nonzero, axis=-1)[..., None], axis=-1)[..., 0]
    half_turn = np.abs(eta) <= HALF_TURN_TOLERANCE
    negative = np.where(half_turn, first < 0.0, eta < 0.0)
    return np.where(negative, -1.0, 1.0)[..., None]


def canonical_hemisphere(Q) -> np.ndarray:
    """``Q`` or ``-Q`` (the same rotation), whichever has ``η ≥ 0``.

    At a half turn (``η = 0``) the first non-zero component of ``ε`` is made
    positive, so the choice is unique for every rotation.
    """
    q = np.asarray(Q, dtype=float)
    return q * _hemisphere_sign(q[..., :1], q[..., 1:])


def quaternion_error(Q, Q_d) -> np.ndarray:
    """Error quaternion ``ΔQ = Q * Q_d⁻¹`` (eq. 27), on the hemisphere ``Δη ≥ 0``.

    ``ΔQ = [1, 0, 0, 0]`` if and only if ``R = R_d``.
    """
    return canonical_hemisphere(quaternion_product(Q, quaternion_inverse(Q_d)))


def rotation_angle(Q, Q_d):
    """Angle ``θ ∈ [0, π]`` of the rotation between unit quaternions ``Q`` and ``Q_d``:
    ``2 atan2(‖Δε‖, |Δη|)`` of the error quaternion (eq. 27), accurate at small angles
    (unlike ``2 acos|Q · Q_d|``). A float for one pair, else an array over the pairs."""
    dq = quaternion_error(Q, Q_d)
    if dq.ndim == 1:
        return 2.0 * math.atan2(float(np.linalg.norm(dq[1:])), abs(float(dq[0])))
    return 2.0 * np.arctan2(np.linalg.norm(dq[..., 1:], axis=-1), np.abs(dq[..., 0]))


def quaternion_jacobian(Q) -> np.ndarray:
    """``J_Q = [-εᵀ; η I₃ - ε̂]``, shape ``(..., 4, 3)`` (eq. 30)."""
    q = np.asarray(Q, dtype=float)
    eta, eps = q[..., 0], q[..., 1:]
    lower = eta[..., None, None] * np.eye(3) - skew(eps)
    return np.concatenate([-eps[..., None, :], lower], axis=-2)


def quaternion_rate(Q, omega) -> np.ndarray:
    """Quaternion derivative ``Q̇ = ½ J_Q ω`` for ``ω`` in the inertial frame (eq. 28-29)."""
    return 0.5 * np.einsum("...ij,...j->...i", quaternion_jacobian(Q), np.asarray(omega, float))


def orientation_error(Q, Q_d) -> np.ndarray:
    """Orientation error ``e_o = Δε = η_d ε - η ε_d - ε̂ ε_d`` (eq. 31).

    The vector part of the error quaternion (eq. 27) taken on the hemisphere
    ``Δη ≥ 0``, so ``Q`` and ``-Q`` (or ``Q_d`` and ``-Q_d``) give the same
    ``e_o`` (at a half turn, ``Δη = 0``, the tie is broken as in
    :func:`canonical_hemisphere`). Shape ``(..., 3)``.
    """
    q = np.asarray(Q, dtype=float)
    qd = np.asarray(Q_d, dtype=float)
    if q.ndim == 1 and qd.ndim == 1:
        dq = quaternion_product(q, quaternion_inverse(qd))
        return dq[1:] * _hemisphere_sign(dq[:1], dq[1:])
    eta, eps = q[..., :1], q[..., 1:]
    eta_d, eps_d = qd[..., :1], qd[..., 1:]
    e_o = eta_d * eps - eta * eps_d - np.cross(eps, eps_d)
    delta_eta = eta * eta_d + np.sum(eps * eps_d, axis=-1, keepdims=True)
    return e_o * _hemisphere_sign(delta_eta, e_o)


def orientation_error_jacobian_form(Q, Q_d) -> np.ndarray:
    """``e_o = -J_Qᵀ Q_d`` (eq. 32), without the hemisphere choice."""
    return -np.einsum("...ji,...j->...i", quaternion_jacobian(Q), np.asarray(Q_d, float))


def orientation_error_difference_form(Q, Q_d) -> np.ndarray:
    """``e_o = J_Qᵀ (Q - Q_d)`` (eq. 33), without the hemisphere choice."""
    dq = np.asarray(Q, float) - np.asarray(Q_d, float)
    return np.einsum("...ji,...j->...i", quaternion_jacobian(Q), dq)


def rotation_matrix_to_quaternion(R) -> np.ndarray:
    """Unit quaternion (scalar-first, ``η ≥ 0``) of rotation matrices ``(..., 3, 3)``."""
    r = np.asarray(R, dtype=float)
    shape = r.shape[:-2]
    q = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat(scalar_first=True)
    return canonical_hemisphere(q).reshape(*shape, 4)


def quaternion_to_rotation_matrix(Q) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions (scalar-first).

    ``R = (η² - εᵀε) I + 2 ε εᵀ + 2 η ε̂`` for a unit quaternion, in closed form (no
    per-call set-up, so it is cheap for one pose inside a control loop); a
    quaternion of another non-zero norm gives the rotation of its normalised value.
    """
    q = np.asarray(Q, dtype=float)
    if q.ndim == 1:  # one pose: plain floats are cheaper than array operations
        w, x, y, z = q.tolist()
    else:
        w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    s = 2.0 / (w * w + x * x + y * y + z * z)
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz = s * x * y, s * x * z, s * y * z
    wx, wy, wz = s * w * x, s * w * y, s * w * z
    rows = [
        [1 - (yy + zz), xy - wz, xz + wy],
        [xy + wz, 1 - (xx + zz), yz - wx],
        [xz - wy, yz + wx, 1 - (xx + yy)],
    ]
    if q.ndim == 1:
        return np.array(rows)
    return np.stack([np.stack(r, -1) for r in rows], -2)


def axis_angle_to_quaternion(rotvec) -> np.ndarray:
    """Quaternion ``[cos(θ/2), k sin(θ/2)]`` of a rotation vector ``k θ`` (eq. 21-22)."""
    rv = np.asarray(rotvec, dtype=float)
    if rv.ndim == 1:
        theta = float(np.sqrt(rv @ rv))
        scale = 0.5 - theta**2 / 48.0 if theta < 1e-8 else np.sin(0.5 * theta) / theta
        return np.array([np.cos(0.5 * theta), *(rv * scale).tolist()])
    theta = np.linalg.norm(rv, axis=-1, keepdims=True)
    half = 0.5 * theta
    # sin(θ/2)/θ, with its series near θ = 0.
    small = theta < 1e-8
    scale = np.where(small, 0.5 - theta**2 / 48.0, np.sin(half) / np.where(small, 1.0, theta))
    return np.concatenate([np.cos(half), rv * scale], axis=-1)


def quaternion_to_axis_angle(Q) -> np.ndarray:
    """Rotation vector ``k θ`` with ``θ ∈ [0, π]`` of unit quaternions."""
    q = canonical_hemisphere(Q)
    if q.ndim == 1:
        sn = float(np.sqrt(q[1:] @ q[1:]))
        theta = 2.0 * np.arctan2(sn, q[0])
        return q[1:] * (2.0 + theta**2 / 12.0 if sn < 1e-8 else theta / sn)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    theta = 2.0 * np.arctan2(s, q[..., :1])
    small = s < 1e-8
    # θ / sin(θ/2), with its series near θ = 0.
    scale = np.where(small, 2.0 + theta**2 / 12.0, theta / np.where(small, 1.0, s))
    return q[..., 1:] * scale


def make_sign_continuous(Q) -> np.ndarray:
    """Flip samples of a quaternion sequence ``(N, 4)`` so consecutive ones agree (Qᵢ·Qᵢ₊₁ ≥ 0)."""
    q = np.array(Q, dtype=float)
    if q.shape[0] < 2:
        return q
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0.0, -1.0, 1.0))])
    return q * flips[:, None]


# ---------------------------------------------------------------------------
# The DS state (eq. 3, Algorithm 1 step 1)
# ---------------------------------------------------------------------------


def express_in_target_frame(p, Q, p_d, Q_d):
    """Poses relative to the target (Algorithm 1, step 1).

    Returns ``p̂ = R_dᵀ (p - p_d)`` and ``Q̂`` the quaternion of ``R_dᵀ R``; the
    target itself becomes ``p̂_d = 0``, ``R̂_d = I``.
    """
    p = np.asarray(p, float)
    q = np.asarray(Q, float)
    qd = np.asarray(Q_d, float)
    if p.ndim == 1 and q.ndim == 1 and qd.ndim == 1:
        R_d = quaternion_to_rotation_matrix(qd)
        return R_d.T @ (p - np.asarray(p_d, float)), quaternion_product(quaternion_inverse(qd), q)
    qd_inv = quaternion_inverse(np.broadcast_to(np.asarray(Q_d, float), q.shape))
    R_d = quaternion_to_rotation_matrix(np.asarray(Q_d, float))
    p_hat = np.einsum("...ji,...j->...i", R_d, p - np.asarray(p_d, float))
    return p_hat, quaternion_product(qd_inv, q)


def pose_error(p, Q, p_d, Q_d) -> np.ndarray:
    """DS state ``ξ = [p - p_d; e_o]`` (eq. 3) with ``e_o`` from eq. 31; shape ``(..., 6)``.

    Positions and quaternions are used as given (all in one frame). For the
    state in the target frame, as Algorithm 1 uses it, see :func:`target_frame_state`.
    """
    p_tilde = np.asarray(p, float) - np.asarray(p_d, float)
    e_o = orientation_error(Q, Q_d)
    if p_tilde.ndim == 1 and e_o.ndim == 1:
        return np.concatenate([p_tilde, e_o])
    p_tilde, e_o = np.broadcast_arrays(p_tilde, e_o)
    return np.concatenate([p_tilde, e_o], axis=-1)


def target_frame_state(p, Q, p_d, Q_d) -> np.ndarray:
    """DS state ``ξ`` (eq. 3) of the current pose expressed in the target frame (Alg. 1, 1-4).

    ``ξ = [p̂; e_o(Q̂, [1,0,0,0])]`` with ``p̂, Q̂`` from :func:`express_in_target_frame`.
    """
    p_hat, q_hat = express_in_target_frame(p, Q, p_d, Q_d)
    return pose_error(p_hat, q_hat, np.zeros(3), IDENTITY_QUATERNION)


# ---------------------------------------------------------------------------
# Reflections (section 3.1, eq. 12-16, Algorithm 1 step 2)
# ---------------------------------------------------------------------------


def householder(n) -> np.ndarray:
    """Householder matrix ``H(n) = I₃ - 2 n nᵀ`` of a unit normal ``n`` (eq. 13)."""
    n = as_vectors(n, "plane normal")
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise HandoverError("the plane normal is zero; give a non-zero normal vector")
    n = n / norm
    return np.eye(3) - 2.0 * n[..., :, None] * n[..., None, :]


def reflect_polar(r, n=YZ_PLANE_NORMAL) -> np.ndarray:
    """Reflect polar vectors (positions, linear velocities): ``r_m = H(n) r`` (eq. 12)."""
    return np.einsum("...ij,...j->...i", householder(n), np.asarray(r, float))


def reflect_pseudo(s, n=YZ_PLANE_NORMAL) -> np.ndarray:
    """Reflect pseudovectors (axes of rotation, ω): ``s_m = det(H) H(n) s`` (eq. 14)."""
    H = householder(n)
    return np.linalg.det(H)[..., None] * np.einsum("...ij,...j->...i", H, np.asarray(s, float))


def mirror_rotation(R, n=YZ_PLANE_NORMAL) -> np.ndarray:
    """Mirror a hand frame about the plane ⟂ n (Algorithm 1, step 2).

    The first column of ``R`` (the hand's x-axis) is reflected as a pseudovector
    (eq. 14), the other two as polar vectors (eq. 12). About the yz-plane this
    negates ``R[0,1], R[0,2], R[1,0], R[2,0]``. The result is a proper rotation.
    """
    r = np.asarray(R, dtype=float)
    x = reflect_pseudo(r[..., :, 0], n)
    y = reflect_polar(r[..., :, 1], n)
    z = reflect_polar(r[..., :, 2], n)
    return np.stack([x, y, z], axis=-1)


def mirror_quaternion(Q, n=YZ_PLANE_NORMAL) -> np.ndarray:
    """Quaternion of the mirrored hand frame: the rotation axis is a pseudovector (eq. 14).

    ``Q_m = [η, det(H) H ε]``; about the yz-plane, ``[η, εx, -εy, -εz]``. Equal to
    :func:`mirror_rotation` in quaternion form.
    """
    q = np.asarray(Q, dtype=float)
    return np.concatenate([q[..., :1], reflect_pseudo(q[..., 1:], n)], axis=-1)


def mirror_pose(p, Q, n=YZ_PLANE_NORMAL):
    """Mirror a pose (position and scalar-first quaternion) about the plane ⟂ n.

    Position by eq. 12, orientation as Algorithm 1, step 2. Returns ``(p_m, Q_m)``.
    """
    return reflect_polar(p, n), mirror_quaternion(Q, n)


def mirror_twist(V, n=YZ_PLANE_NORMAL) -> np.ndarray:
    """Mirror a twist ``V = [v; ω]``: ``v`` polar (eq. 15), ``ω`` pseudovector (eq. 16)."""
    V = np.asarray(V, dtype=float)
    return np.concatenate([reflect_polar(V[..., :3], n), reflect_pseudo(V[..., 3:], n)], axis=-1)


def mirror_state(xi, n=YZ_PLANE_NORMAL) -> np.ndarray:
    """Mirror a DS state ``ξ = [p̃; e_o]`` in the target frame.

    ``p̃`` is polar; ``e_o`` (the vector part of the error quaternion) is a
    pseudovector, so this equals the state of the mirrored pose.
    """
    return mirror_twist(xi, n)


# ---------------------------------------------------------------------------
# Twists from sampled poses (section 4.1)
# ---------------------------------------------------------------------------


def check_time_stamps(t, name: str = "time stamps") -> np.ndarray:
    """Return ``t`` as a finite, strictly increasing 1-D array; raise otherwise."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise HandoverError(f"{name} must be a 1-D array of at least 2 samples; got {t.shape}")
    if not np.all(np.isfinite(t)):
        i = int(np.argmax(~np.isfinite(t)))
        raise HandoverError(f"{name} contain a non-finite value at sample {i}")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0))
        raise HandoverError(
            f"{name} are not strictly increasing: t[{i + 1}] = {t[i + 1]:g} ≤ t[{i}] = {t[i]:g}; "
            "sort the samples and remove duplicated time stamps."
        )
    return t


def as_pose_sequence(t, p, Q, what: str = "a pose sequence", error=HandoverError):
    """Checked ``(t (N,), p (N, 3), Q (N, 4))`` of a sampled pose sequence.

    Time stamps strictly increasing, positions finite, quaternions unit length within
    10⁻³ (renormalised), all of one length N; otherwise ``error`` naming ``what``.
    """
    t = check_time_stamps(t, f"{what}: time stamps")
    p = as_vectors(p, f"{what}: positions")
    Q = as_unit_quaternions(Q, f"{what}: quaternions")
    if p.shape != (t.size, 3) or Q.shape != (t.size, 4):
        raise error(
            f"{what} needs t (N,), p (N, 3), Q (N, 4) of one length N; got "
            f"{t.shape}, {p.shape}, {Q.shape}"
        )
    return t, p, Q


def twists_from_poses(t, p, Q) -> np.ndarray:
    """Twists ``V = [v; ω]`` of a sampled pose sequence by forward differences (section 4.1).

    ``v(t₁) = (p(t₂) - p(t₁)) / (t₂ - t₁)`` and ``ω(t₁) = k δθ / (t₂ - t₁)`` with
    ``k δθ`` the axis-angle of ``R(t₂) R(t₁)ᵀ`` (so ``ω`` is in the frame of the
    poses). ``t`` is ``(N,)``, ``p`` ``(N, 3)``, ``Q`` ``(N, 4)``; returns
    ``(N - 1, 6)``, one twist per sample but the last.
    """
    t, p, Q = as_pose_sequence(t, p, Q, "twists_from_poses")
    dt = np.diff(t)[:, None]
    v = np.diff(p, axis=0) / dt
    dq = quaternion_product(Q[1:], quaternion_inverse(Q[:-1]))  # R(t2) R(t1)^T
    omega = quaternion_to_axis_angle(dq) / dt
    return np.concatenate([v, omega], axis=-1)


def minimum_jerk(tau) -> np.ndarray:
    """Minimum-jerk phase ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`` on ``τ ∈ [0, 1]`` (clipped): the
    time law of the synthetic reaches (section 4.1's demonstrations are human reaches)."""
    tau = np.clip(np.asarray(tau, float), 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def minimum_jerk_rate(tau) -> np.ndarray:
    """ds/dτ = 30 τ² (1 − τ)² of :func:`minimum_jerk`, τ clipped to [0, 1]."""
    tau = np.clip(np.asarray(tau, float), 0.0, 1.0)
    return 30.0 * tau**2 * (1.0 - tau) ** 2


def moving_average(x, window: int) -> np.ndarray:
    """Centred moving average along the first axis (section 4.1), same length as ``x``.

    Near the ends the edge sample is repeated, so the output has no NaN and a
    constant signal stays constant. ``window = 1`` returns ``x`` unchanged.
    """
    x = np.asarray(x, dtype=float)
    if int(window) != window or window < 1:
        raise HandoverError(f"moving-average window must be a positive integer; got {window}")
    if window == 1 or x.shape[0] == 0:
        return x.copy()
    return uniform_filter1d(x, size=int(window), axis=0, mode="nearest")


def integrate_pose(p, Q, V, dt: float):
    """One step of pose integration under a world-frame twist ``V = [v; ω]``.

    Position by explicit Euler; orientation by the exponential map, which keeps
    the quaternion on the unit sphere exactly (the closed form of eq. 29 over
    one step with constant ω). Returns ``(p', Q')``.
    """
    V = np.asarray(V, float)
    p_next = np.asarray(p, float) + dt * V[..., :3]
    dq = axis_angle_to_quaternion(dt * V[..., 3:])
    q_next = quaternion_product(dq, Q)
    q_next /= np.linalg.norm(q_next, axis=-1, keepdims=True)
    return p_next, q_next
