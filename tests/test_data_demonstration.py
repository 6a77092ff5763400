"""Demonstration validation: every rejection names the source, the sample and the problem."""

from __future__ import annotations

import numpy as np
import pytest
from tolerances import assert_same_bits

from handover_drake import geometry
from handover_drake.data import MIN_SAMPLES, Demonstration
from handover_drake.errors import DataError, HandoverError
from handover_drake.geometry import UNIT_QUATERNION_TOLERANCE


def make(n=20, **kw):
    t = np.linspace(0.0, 1.0, n)
    p = np.stack([t, 0.5 * t, np.zeros(n)], axis=1)
    Q = geometry.axis_angle_to_quaternion(np.outer(t, [0.0, 0.0, 1.0]))
    args = dict(t=t, p=p, Q=Q, target_p=p[-1], target_Q=Q[-1], source="demo.csv")
    args.update(kw)
    return Demonstration(**args)


def test_valid_demonstration_properties():
    d = make()
    assert d.n_samples == 20 and d.dim == 6 and not d.moving_target
    assert d.duration == pytest.approx(1.0)
    assert d.sample_rate == pytest.approx(19.0)
    assert d.target_quaternions().shape == (20, 4)
    pos_only = make(Q=None, target_Q=None)
    assert pos_only.dim == 3
    assert_same_bits(pos_only.target_rotations()[0], np.eye(3),
        why="a position-only demonstration's target rotation is the identity, set by construction")


def test_nan_row_is_rejected_naming_file_and_sample():
    d = make()
    p = d.p.copy()
    p[7, 1] = np.nan
    with pytest.raises(DataError, match=r"demo\.csv: sample 7: position is NaN"):
        make(p=p)


def test_duplicated_time_stamp_is_rejected():
    t = np.linspace(0.0, 1.0, 20)
    t[5] = t[4]
    with pytest.raises(DataError, match=r"demo\.csv: sample 5: duplicated time stamp"):
        make(t=t)
    t = np.linspace(0.0, 1.0, 20)
    t[5] = t[3]
    with pytest.raises(DataError, match="sample 5: decreasing time stamp"):
        make(t=t)


def test_non_unit_quaternion_rejected_beyond_tolerance_renormalised_within():
    d = make()
    Q = d.Q.copy()
    Q[3] *= 1.0 + 0.5 * UNIT_QUATERNION_TOLERANCE
    ok = make(Q=Q)
    np.testing.assert_allclose(np.linalg.norm(ok.Q, axis=1), 1.0, atol=1e-12)
    Q[3] = d.Q[3] * (1.0 + 3.0 * UNIT_QUATERNION_TOLERANCE)
    with pytest.raises(DataError, match=r"demo\.csv: sample 3: quaternion is not unit length"):
        make(Q=Q)


def test_quaternion_signs_made_continuous():
    d = make()
    Q = d.Q.copy()
    Q[5:9] *= -1.0
    fixed = make(Q=Q)
    assert np.all(np.sum(fixed.Q[1:] * fixed.Q[:-1], axis=1) > 0)
    np.testing.assert_allclose(fixed.Q, d.Q, atol=1e-12)


def test_too_short_and_wrong_shapes():
    with pytest.raises(DataError, match=f"at least {MIN_SAMPLES}"):
        make(n=MIN_SAMPLES - 1)
    with pytest.raises(DataError, match="target position must have shape"):
        make(target_p=np.zeros(2))
    d = make()
    with pytest.raises(DataError, match="position must have shape"):
        make(p=d.p[:-1])
    with pytest.raises(DataError, match="orientations need 3-D"):
        make(p=d.p[:, :2], target_p=np.zeros(2))


def test_errors_are_one_line_handover_errors():
    with pytest.raises(HandoverError) as info:
        make(t=np.zeros(20))
    assert "\n" not in str(info.value)


def test_select_keeps_per_sample_target():
    d = make()
    moving = make(target_p=d.p + 0.1, target_Q=d.Q)
    part = moving.select(slice(2, 10))
    assert part.moving_target and part.n_samples == 8
    np.testing.assert_allclose(part.target_p, d.p[2:10] + 0.1)
