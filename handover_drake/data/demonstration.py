"""One recorded reaching motion of the giver's hand, validated on construction.

A :class:`Demonstration` holds time stamps, the giver's hand positions and unit
quaternions (scalar-first, as everywhere in the package) and the giver's
*target* pose: the receiver's hand frame rotated 180° about its y-axis plus a
constant offset (section 3; see :func:`giver_target_pose`),
either fixed or one per sample (a moving receiver hand). Position-only data
(``Q is None``) and planar data (positions of shape ``(N, 2)``) are allowed.

Every rejection raises :class:`~handover_drake.errors.DataError` naming the
source file, the sample and the problem.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from handover_drake import geometry
from handover_drake.errors import DataError

#: Rotation taking the receiver's hand frame to the giver's target frame: 180° about y.
RECEIVER_TO_TARGET = np.array([0.0, 0.0, 1.0, 0.0])


def giver_target_pose(receiver_p, receiver_Q, offset=(0.0, 0.0, 0.0)):
    """The giver's target pose from the receiver's hand pose (section 3).

    ``R_d = R_r R_y(π)`` and ``p_d = p_r + R_r offset``: the receiver's hand frame
    rotated by 180° about its own y-axis, shifted by a constant ``offset`` given
    in the receiver's hand frame (towards the free part of the object). Vectorised
    over samples: ``receiver_p (..., 3)``, ``receiver_Q (..., 4)`` scalar-first.
    Returns ``(p_d, Q_d)``.
    """
    p_r = np.asarray(receiver_p, float)
    q_r = np.asarray(receiver_Q, float)
    q_r = q_r / np.linalg.norm(q_r, axis=-1, keepdims=True)  # recorded files are rounded
    offset = _offset(offset)
    R_r = geometry.quaternion_to_rotation_matrix(q_r)
    p_d = p_r + np.einsum("...ij,j->...i", R_r, offset)
    Q_d = geometry.quaternion_product(q_r, np.broadcast_to(RECEIVER_TO_TARGET, q_r.shape))
    return p_d, Q_d


def _offset(offset) -> np.ndarray:
    o = np.asarray(offset, dtype=float)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise DataError(f"target offset must be 3 finite numbers (metres); got {offset!r}")
    return o


#: Fewest samples a demonstration may have (a twist needs two; filtering and
#: trimming need a few more).
MIN_SAMPLES = 5

@dataclass
class Demonstration:
    """A giver-hand trajectory and its target pose.

    Attributes
    ----------
    t : (N,) time stamps in seconds, strictly increasing.
    p : (N, 3) giver hand positions in metres (``(N, 2)`` for planar data).
    Q : (N, 4) giver hand unit quaternions, scalar-first, sign-continuous; ``None``
        for position-only data.
    target_p : (3,) or (N, 3) the giver's target position (fixed or per sample).
    target_Q : (4,) or (N, 4) the giver's target orientation (scalar-first);
        ``None`` means the identity (the recording frame), e.g. for position-only data.
    source : where the data came from (file name, and the demonstration inside it).
    meta : free-form details (sample rate, units, ...).
    """

    t: np.ndarray
    p: np.ndarray
    Q: np.ndarray | None
    target_p: np.ndarray
    target_Q: np.ndarray | None = None
    source: str = "<memory>"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        src = str(self.source)
        self.source = src
        self.t = _time_stamps(self.t, src)
        n = self.t.size
        self.p = _finite(self.p, "position", src, (n, None))
        d = self.p.shape[1]
        if d not in (2, 3):
            raise DataError(f"{src}: positions must have 2 or 3 columns; got {d}")
        self.target_p = _finite(self.target_p, "target position", src, (n, d), fixed_ok=True)
        if self.Q is not None:
            if d != 3:
                raise DataError(f"{src}: orientations need 3-D positions; got {d}-D positions")
            self.Q = geometry.make_sign_continuous(_unit(self.Q, "quaternion", src, n))
        if self.target_Q is not None:
            if d != 3:
                raise DataError(f"{src}: a target orientation needs 3-D positions")
            tq = _unit(self.target_Q, "target quaternion", src, n, fixed_ok=True)
            self.target_Q = geometry.make_sign_continuous(tq) if tq.ndim == 2 else tq

    # -- derived quantities -------------------------------------------------

    @property
    def n_samples(self) -> int:
        return int(self.t.size)

    @property
    def dim(self) -> int:
        """Dimension of the DS state this demonstration gives: 6, 3 (positions) or 2."""
        return 6 if self.Q is not None else int(self.p.shape[1])

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def sample_rate(self) -> float:
        """Median sampling rate in Hz."""
        return float(1.0 / np.median(np.diff(self.t)))

    @property
    def moving_target(self) -> bool:
        return self.target_p.ndim == 2 or (self.target_Q is not None and self.target_Q.ndim == 2)

    def target_positions(self) -> np.ndarray:
        """Target position per sample, ``(N, d)``."""
        return np.broadcast_to(self.target_p, self.p.shape).copy()

    def target_quaternions(self) -> np.ndarray:
        """Target quaternion per sample, ``(N, 4)`` (the identity if none is given)."""
        q = geometry.IDENTITY_QUATERNION if self.target_Q is None else self.target_Q
        return np.broadcast_to(q, (self.n_samples, 4)).copy()

    def target_rotations(self) -> np.ndarray:
        """Target rotation matrix per sample, ``(N, 3, 3)``."""
        return geometry.quaternion_to_rotation_matrix(self.target_quaternions())

    def select(self, index) -> Demonstration:
        """A new demonstration made of the samples ``index`` (a slice or an index array)."""
        tp = self.target_p[index] if self.target_p.ndim == 2 else self.target_p
        tq = self.target_Q
        if tq is not None and tq.ndim == 2:
            tq = tq[index]
        return Demonstration(
            t=self.t[index],
            p=self.p[index],
            Q=None if self.Q is None else self.Q[index],
            target_p=tp,
            target_Q=tq,
            source=self.source,
            meta=dict(self.meta),
        )


# ---------------------------------------------------------------------------
# Validation, each message naming the source, the sample and the problem
# ---------------------------------------------------------------------------


def _time_stamps(t, src: str) -> np.ndarray:
    t = _as_float(t, "time stamps", src)
    if t.ndim != 1:
        raise DataError(f"{src}: time stamps must be one value per sample; got shape {t.shape}")
    if t.size < MIN_SAMPLES:
        raise DataError(
            f"{src}: only {t.size} samples; a demonstration needs at least {MIN_SAMPLES}. "
            "Check that the file is complete."
        )
    bad = ~np.isfinite(t)
    if np.any(bad):
        raise DataError(f"{src}: sample {int(np.argmax(bad))}: time stamp is NaN or inf")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0)) + 1
        what = "duplicated" if dt[i - 1] == 0 else "decreasing"
        raise DataError(
            f"{src}: sample {i}: {what} time stamp (t = {t[i]:g} after {t[i - 1]:g}); "
            "time stamps must be strictly increasing: sort the samples and drop duplicates."
        )
    return t


def _as_float(a, what: str, src: str) -> np.ndarray:
    try:
        return np.array(a, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{src}: {what} are not numeric") from None


def _finite(a, what: str, src: str, shape, fixed_ok: bool = False) -> np.ndarray:
    """Float array of shape ``shape`` (``None`` = any), or ``shape[1:]`` if ``fixed_ok``."""
    a = _as_float(a, what, src)
    n, d = shape
    ok = a.ndim == 2 and a.shape[0] == n and (d is None or a.shape[1] == d)
    if fixed_ok and a.ndim == 1 and a.shape[0] == d:
        ok = True
    if not ok:
        want = f"({n}, {d if d is not None else 'd'})" + (f" or ({d},)" if fixed_ok else "")
        raise DataError(f"{src}: {what} must have shape {want}; got {a.shape}")
    bad = ~np.isfinite(a)
    if np.any(bad):
        if a.ndim == 1:
            raise DataError(f"{src}: {what} contains NaN or inf")
        i = int(np.argwhere(bad)[0][0])
        raise DataError(
            f"{src}: sample {i}: {what} is NaN or inf ({a[i].tolist()}); "
            "remove the rows with missing tracking or fill the gap."
        )
    return a


def _unit(Q, what: str, src: str, n: int, fixed_ok: bool = False) -> np.ndarray:
    q = _finite(Q, what, src, (n, 4), fixed_ok=fixed_ok)
    norms = np.linalg.norm(q, axis=-1)
    bad = np.abs(norms - 1.0) > geometry.UNIT_QUATERNION_TOLERANCE
    if np.any(bad):
        where = f"sample {int(np.argmax(np.atleast_1d(bad)))}: " if q.ndim == 2 else ""
        k = int(np.argmax(np.atleast_1d(bad)))
        raise DataError(
            f"{src}: {where}{what} is not unit length (|Q| = {np.atleast_1d(norms)[k]:.4g}, "
            f"tolerance {geometry.UNIT_QUATERNION_TOLERANCE:g}); check the column order "
            "(scalar-first w, x, y, z vs scalar-last) and the units."
        )
    return q / norms[..., None]
