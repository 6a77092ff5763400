"""Mirroring of a half-space model about the target's yz-plane: the one implementation.

A model ``f̂`` trained on the half-space ``x̂ < 0`` of the target frame is used on the
other half through the mirror map ``M`` of the state (eq. 12 for the position, eq. 14 for
the orientation error's vector part, a pseudovector) and of the twist (eq. 15, 16): in
the target frame ``M = diag(-1, 1, 1, 1, -1, -1)`` for ``ξ = [p̂; e_o]`` and
``V = [v̂; ω̂]`` (``diag(-1, 1, 1)`` for a position-only model). ``M`` is orthogonal,
symmetric and involutive (``M = Mᵀ = M⁻¹``).

Two modes:

``hard``
    The paper's Algorithm 1 exactly: ``V = f̂(ξ)`` for ``x̂ ≤ 0`` and ``V = M f̂(M ξ)``
    for ``x̂ > 0``. Where the learned ``v̂ₓ`` is not zero on the plane, ``v̂ₓ`` flips sign
    across it, so the commanded twist jumps there.

``smooth`` (the default)
    A convex blend of the field and its reflection across the band ``|x̂| < δ``:

    ``V(ξ) = (1 − w(x̂)) f̂(ξ) + w(x̂) M f̂(M ξ)``

    with ``w(x̂) = S((x̂ + δ) / 2δ)`` and ``S(s) = 3s² − 2s³`` clipped to ``[0, 1]`` (C¹:
    ``w = 0`` for ``x̂ ≤ −δ``, ``1`` for ``x̂ ≥ δ``, ``½`` on the plane). Outside the band
    it equals ``hard``. Because ``w(−x̂) = 1 − w(x̂)`` the blended field is as mirror
    symmetric as Algorithm 1's: ``V(M ξ) = M V(ξ)``. It is continuous, and Lipschitz
    with the constant of ``f̂`` plus ``max|w'| · ‖f̂(ξ) − M f̂(M ξ)‖ = 3/(2δ) · ‖…‖``:
    across the plane the twist changes by a bounded amount per millimetre, with no
    sign flip.

Why blending keeps Theorem 1 (the pose state, position and orientation parts)
-----------------------------------------------------------------------------
Along the DS the Lyapunov function ``W = ½ p̃ᵀp̃ + (Q − Q_d)ᵀ(Q − Q_d)`` (eq. 7) has
``Ẇ = p̃ᵀ v + e_oᵀ ω = ξᵀ V`` (proof of Theorem 1, with eq. 29 and 33), and
``ξᵀ f̂(ξ) = Σ_k h^k(ξ) ξᵀ ½(A^k + A^kᵀ) ξ < 0`` for every ``ξ ≠ 0`` (eq. 5, 6).

1. *The reflection leaves W invariant.* Position: ``‖H p̃‖ = ‖p̃‖`` (H a Householder
   reflection). Orientation: in the target frame ``Q_d = [1, 0, 0, 0]`` and the mirrored
   hand's quaternion is ``[η, det(H) H ε]`` (eq. 14), so ``(Q − Q_d)ᵀ(Q − Q_d) =
   (η − 1)² + ‖ε‖²`` is unchanged, and ``e_o`` is mapped to ``det(H) H e_o`` — the
   state of the mirrored pose is ``M ξ``, with ``M`` orthogonal.
2. *The reflected field decreases W.* ``ξᵀ M f̂(M ξ) = (M ξ)ᵀ f̂(M ξ) < 0`` for
   ``ξ ≠ 0``, since ``Mᵀ = M`` and ``M ξ ≠ 0``.
3. *So does any convex blend.* For ``w ∈ [0, 1]``,
   ``Ẇ = ξᵀ V = (1 − w) ξᵀ f̂(ξ) + w (M ξ)ᵀ f̂(M ξ) < 0``: a convex combination of two
   negative numbers. The weight may depend on the state in any way (it is not
   differentiated).

The position part and the orientation part are not separated by the argument: each of
``f̂(ξ)`` and ``M f̂(M ξ)`` couples them, and ``Ẇ`` is the sum ``p̃ᵀv + e_oᵀω`` in both.
For a position-only model the same steps hold with ``W = ½‖p̃‖²`` and ``M = H``.
Hence ``smooth`` is globally asymptotically stable whenever ``f̂`` is, and so is the
two-DS system of Theorem 2 (its ``Ẇ`` is a sum of two such terms).
"""

from __future__ import annotations

import numpy as np

from handover_drake import geometry
from handover_drake.errors import HandoverError

#: Mirroring modes: Algorithm 1 (``hard``), the blended field (``smooth``), none (``off``).
MIRRORING_MODES = ("smooth", "hard", "off")
#: Half-width δ of the blending band of ``smooth`` about the plane x̂ = 0 (m).
DEFAULT_BAND = 0.05

#: ``M`` as sign patterns, from the reflections about the target's yz-plane (eq. 12-16 in
#: :mod:`handover_drake.geometry`): a pose state or twist (6: ``p̂``, ``v̂`` polar, ``e_o``,
#: ``ω̂`` pseudovectors), a position (3) and a planar position (2).
MIRROR_SIGNS = {
    6: geometry.mirror_state(np.ones(6)),
    3: geometry.reflect_polar(np.ones(3)),
    2: geometry.reflect_polar(np.ones(3))[:2],
}


def mirroring_mode(mirroring) -> str:
    """Normalise a mirroring setting: ``True`` → ``"smooth"``, ``False`` → ``"off"``."""
    if mirroring is True:
        return "smooth"
    if mirroring is False or mirroring is None:
        return "off"
    if isinstance(mirroring, str) and mirroring in MIRRORING_MODES:
        return mirroring
    raise HandoverError(
        f"mirroring must be one of {MIRRORING_MODES} (or true/false); got {mirroring!r}"
    )


def mirror_signs(dim: int) -> np.ndarray:
    """The diagonal of ``M`` for a state of dimension ``dim`` (6 pose, 3 position, 2 planar)."""
    try:
        return MIRROR_SIGNS[int(dim)]
    except KeyError:
        raise HandoverError(f"mirroring needs a 2-, 3- or 6-D state; got dimension {dim}") from None


def blend_weight(x, band: float = DEFAULT_BAND) -> np.ndarray:
    """``w(x̂) = S((x̂ + δ)/2δ)``, ``S(s) = 3s² − 2s³`` on ``[0, 1]``: 0 at ``x̂ ≤ −δ``, 1 at
    ``x̂ ≥ δ``, ½ on the plane; ``w(−x̂) = 1 − w(x̂)``."""
    if not (np.isfinite(band) and band > 0):
        raise HandoverError(f"the mirroring band δ must be a positive length in m; got {band}")
    s = np.clip((np.asarray(x, float) + band) / (2.0 * band), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def blend_weight_one(x: float, band: float = DEFAULT_BAND) -> float:
    """:func:`blend_weight` of one ``x̂`` in float arithmetic (the control loop's path; the
    band is not checked here)."""
    s = (x + band) / (2.0 * band)
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)


def hard_weight(x) -> np.ndarray:
    """Algorithm 1's switch: 1 where ``x̂ > 0`` (mirrored), else 0."""
    return (np.asarray(x, float) > 0.0).astype(float)


def mirrored_field(predict, xi, mode: str = "smooth", band: float = DEFAULT_BAND):
    """``V`` of a half-space model ``predict`` (``f̂``: ``(N, d) -> (N, d)``) at states ``xi``.

    ``mode``: ``"off"`` (``f̂(ξ)``), ``"hard"`` (Algorithm 1) or ``"smooth"`` (the blend of
    the module docstring). ``xi`` is ``(d,)`` or ``(N, d)``, its first entry ``x̂``.
    Returns ``(V, w)``: the twists and the weight of the reflected field per state.
    """
    mode = mirroring_mode(mode)
    xi = np.asarray(xi, float)
    single = xi.ndim == 1
    X = np.atleast_2d(xi)
    if mode == "off":
        V, w = predict(X), np.zeros(len(X))
    else:
        M = mirror_signs(X.shape[1])
        w = hard_weight(X[:, 0]) if mode == "hard" else blend_weight(X[:, 0], band)
        V = np.empty_like(X)
        plain, mirrored = w < 1.0, w > 0.0
        V_plain = predict(X[plain]) if np.any(plain) else None
        V_mirr = predict(X[mirrored] * M) * M if np.any(mirrored) else None
        if V_plain is not None:
            V[plain] = V_plain * (1.0 - w[plain])[:, None]
        if V_mirr is not None:
            both = plain[mirrored]
            V_m = V_mirr * w[mirrored][:, None]
            V[mirrored] = np.where(both[:, None], V[mirrored] + V_m, V_m)
    return (V[0], w[0]) if single else (V, w)


def folded_state(xi, mode: str = "smooth") -> np.ndarray:
    """The state the half-space model mostly sees: ``M ξ`` where ``x̂ > 0`` (unless ``off``).

    Used to judge whether a state lies in the model's domain (its training half-space).
    """
    xi = np.asarray(xi, float)
    if mirroring_mode(mode) == "off":
        return xi
    M = mirror_signs(xi.shape[-1])
    return np.where(xi[..., :1] > 0.0, xi * M, xi)
