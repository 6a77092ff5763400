"""The mirroring hypothesis test of section 3.2 on SYNTHETIC repeated demonstrations."""

from __future__ import annotations

import numpy as np
import pytest

from handover_drake.errors import HandoverError
from handover_drake.evaluation.mirroring import (
    PoseTrajectory,
    align_to_reference,
    synthetic_mirroring_demonstrations,
    validate_mirroring,
)
from handover_drake.geometry import mirror_pose


@pytest.mark.parametrize("seed", [0, 1])
def test_data_obeying_mirroring_lies_in_the_admissible_region(seed):
    A, B = synthetic_mirroring_demonstrations(10, obey=True, seed=seed)
    r = validate_mirroring(A, B)
    d = r.as_dict()
    assert d["n_within_pairs"] == 45 and d["n_mirrored_pairs"] == 100
    # as often inside as the repetitions from P themselves
    assert r.relative_inside_fraction > 0.8
    assert r.below_upper_fraction > 0.55
    assert r.inside_fraction_position > 0.45


@pytest.mark.parametrize("seed", [0, 1])
def test_data_violating_mirroring_falls_outside(seed):
    A, B = synthetic_mirroring_demonstrations(10, obey=False, seed=seed)
    r = validate_mirroring(A, B)
    assert r.relative_inside_fraction < 0.4
    assert r.below_upper_fraction < 0.3
    obey = validate_mirroring(*synthetic_mirroring_demonstrations(10, obey=True, seed=seed))
    assert obey.inside_fraction > 2 * r.inside_fraction


def test_exact_mirror_images_give_the_within_fraction():
    # T_mj = reflection of T_j exactly: the reflected set equals the set from P, so the
    # mirrored distance trajectories contain the within ones (plus i = j zeros).
    A, _ = synthetic_mirroring_demonstrations(5, obey=True, seed=3)
    B = [PoseTrajectory(*mirror_pose(a.p, a.Q)) for a in A]
    r = validate_mirroring(A, B)
    n, T = len(A), len(A[0].p)
    assert r.mirrored_position.shape == (n * n, T)
    # i = j pairs are zero distance; i != j pairs are the within pairs, each twice
    zero_rows = np.all(r.mirrored_position < 1e-12, axis=1)
    assert zero_rows.sum() == n
    np.testing.assert_allclose(np.sort(r.mirrored_position[~zero_rows], axis=0),
                               np.sort(np.concatenate([r.within_position] * 2), axis=0),
                               atol=1e-9)
    # so the inside fraction is the within one, diluted by the n zero rows
    zero_inside = float(np.mean(r.region.inside(np.zeros((1, T)), np.zeros((1, T)))))
    expected = ((n - 1) * r.within_inside_fraction + zero_inside) / n
    assert r.inside_fraction == pytest.approx(expected, abs=1e-12)
    assert r.relative_inside_fraction == pytest.approx(expected / r.within_inside_fraction)
    assert r.relative_inside_fraction > 0.75


def test_region_narrows_toward_the_target():
    A, B = synthetic_mirroring_demonstrations(10, obey=True, seed=0)
    r = validate_mirroring(A, B)
    std = r.region.position_std
    assert std[-5:].mean() < 0.5 * std[:5].mean()


def test_align_to_reference_keeps_the_reference_length():
    A, _ = synthetic_mirroring_demonstrations(3, seed=4)
    out = align_to_reference(A[0], A[1])
    assert out.p.shape == A[0].p.shape and out.Q.shape == A[0].Q.shape
    np.testing.assert_allclose(np.linalg.norm(out.Q, axis=1), 1.0)
    same = align_to_reference(A[0], A[0])
    np.testing.assert_allclose(same.p, A[0].p)


def test_position_only_trajectories_work():
    A, B = synthetic_mirroring_demonstrations(6, obey=True, seed=0)
    r = validate_mirroring([PoseTrajectory(a.p) for a in A], [PoseTrajectory(b.p) for b in B])
    assert r.within_orientation is None and r.as_dict()["position_only"]
    assert r.relative_inside_fraction > 0.7


def test_bad_input_is_rejected():
    A, B = synthetic_mirroring_demonstrations(4, seed=0)
    with pytest.raises(HandoverError, match="at least 3"):
        validate_mirroring(A[:2], B)
    with pytest.raises(HandoverError, match="P_m"):
        validate_mirroring(A, [])
    with pytest.raises(HandoverError, match="position-only"):
        validate_mirroring(A, [PoseTrajectory(b.p) for b in B])
    with pytest.raises(HandoverError, match="x < 0"):
        synthetic_mirroring_demonstrations(start=(0.3, 0, 0))
    with pytest.raises(HandoverError, match="as a trajectory"):
        validate_mirroring(A, ["not a trajectory"])
