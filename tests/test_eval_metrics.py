"""DTW (eq. 17-18) and the metrics M1-M3 (eq. 19-20) against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from tolerances import assert_same_bits

from handover_drake.errors import HandoverError
from handover_drake.evaluation import (
    Trajectory,
    align_poses,
    compare_trajectories,
    cosine_distance,
    evaluate_pairs,
    normalized_distance,
    orientation_distance,
    pose_cost_matrix,
    quaternion_cosine_distance,
    velocity_direction_distance,
    velocity_distance,
)
from handover_drake.geometry import axis_angle_to_quaternion

I4 = np.array([1.0, 0.0, 0.0, 0.0])


# --- eq. 17, 18 and the cosine distance ------------------------------------------------


def test_normalized_distance_hand_values():
    # ½ |u-v|² / (|u|²+|v|²)
    assert normalized_distance([1, 0, 0], [0, 1, 0]) == pytest.approx(0.5)
    assert normalized_distance([1, 2, 3], [1, 2, 3]) == 0.0
    assert normalized_distance([1, 0, 0], [-1, 0, 0]) == pytest.approx(1.0)
    assert normalized_distance([2, 0, 0], [1, 0, 0]) == pytest.approx(0.5 * 1 / 5)
    assert normalized_distance([0, 0, 0], [0, 3, 0]) == pytest.approx(0.5)
    # 0/0 is defined as 0, never NaN
    assert normalized_distance(np.zeros(3), np.zeros(3)) == 0.0


def test_orientation_distance_is_sine_of_half_angle():
    for angle in (0.0, 0.3, 1.0, np.pi):
        q = axis_angle_to_quaternion([0.0, 0.0, angle])
        assert orientation_distance(q, I4) == pytest.approx(abs(np.sin(angle / 2)), abs=1e-12)
        assert orientation_distance(-q, I4) == pytest.approx(abs(np.sin(angle / 2)), abs=1e-12)


def test_cosine_distance_hand_values_and_rest_convention():
    assert cosine_distance([1, 0, 0], [0, 2, 0]) == pytest.approx(1.0)
    assert cosine_distance([1, 0, 0], [3, 0, 0]) == pytest.approx(0.0)
    assert cosine_distance([1, 0, 0], [-1, 0, 0]) == pytest.approx(2.0)
    assert cosine_distance([1, 1, 0], [1, 0, 0]) == pytest.approx(1 - 1 / np.sqrt(2))
    # rest: both zero -> 0, one zero -> 1; below the threshold counts as zero
    assert cosine_distance(np.zeros(3), np.zeros(3)) == 0.0
    assert cosine_distance(np.zeros(3), [1, 0, 0]) == 1.0
    assert cosine_distance([1e-5, 0, 0], [-1e-5, 0, 0], rest=1e-3) == 0.0
    assert cosine_distance([1e-5, 0, 0], [1, 0, 0], rest=1e-3) == 1.0


def test_quaternion_cosine_distance_uses_the_hemisphere():
    q = axis_angle_to_quaternion([0.4, -0.2, 0.1])
    assert quaternion_cosine_distance(q, q) == pytest.approx(0.0, abs=1e-12)
    assert quaternion_cosine_distance(q, -q) == pytest.approx(0.0, abs=1e-12)
    r = axis_angle_to_quaternion([0, 0, np.pi / 2])
    assert quaternion_cosine_distance(r, I4) == pytest.approx(1 - np.cos(np.pi / 4))


def test_velocity_distances_hand_values():
    V1 = np.array([[1.0, 0, 0, 0, 0, 1.0]])
    V2 = np.array([[0.0, 1, 0, 0, 0, 1.0]])
    # d2 = ½ (1 + 0), d3 = ½ (½ + 0)
    assert velocity_direction_distance(V1, V2)[0] == pytest.approx(0.5)
    assert velocity_distance(V1, V2)[0] == pytest.approx(0.25)
    # zero angular velocities on both sides: that half is 0, no NaN
    V1[0, 3:] = 0.0
    V2[0, 3:] = 0.0
    assert velocity_direction_distance(V1, V2)[0] == pytest.approx(0.5)
    assert velocity_distance(V1, V2)[0] == pytest.approx(0.25)
    # position-only variant
    assert velocity_distance(V1[:, :3], V2[:, :3])[0] == pytest.approx(0.5)
    with pytest.raises(HandoverError, match="columns"):
        velocity_distance(V1, V2[:, :3])


# --- DTW ------------------------------------------------------------------------------


def test_cost_matrix_hand_values():
    p1 = np.array([[1.0, 0, 0], [0, 1, 0]])
    p2 = np.array([[1.0, 0, 0], [0, 0, 1], [-1, 0, 0]])
    q90 = axis_angle_to_quaternion([0, 0, np.pi / 2])
    Q1 = np.array([I4, I4])
    Q2 = np.array([I4, q90, I4])
    C = pose_cost_matrix(p1, Q1, p2, Q2)
    s = np.sin(np.pi / 4)
    expected = np.array([[0.0, 0.5 + s, 1.0], [0.5, 0.5 + s, 0.5]])
    np.testing.assert_allclose(C, expected, atol=1e-12)
    np.testing.assert_allclose(pose_cost_matrix(p1, None, p2, None), [[0, .5, 1], [.5, .5, .5]])
    with pytest.raises(HandoverError, match="orientations"):
        pose_cost_matrix(p1, Q1, p2, None)


def test_dtw_aligns_a_time_stretched_copy_with_zero_cost():
    s = np.linspace(0, 1, 20)
    p = np.stack([-1 + s, 0.5 * s, np.sin(3 * s)], axis=1)
    Q = axis_angle_to_quaternion(np.outer(1 - s, [0.3, 0.2, -0.1]))
    idx = np.repeat(np.arange(20), [1 + (k % 3 == 0) for k in range(20)])
    al = align_poses(p, Q, p[idx], Q[idx])
    assert al.distance == pytest.approx(0.0, abs=1e-12)
    assert_same_bits(idx[al.index2], al.index1, why="integer indices")


def test_dtw_of_two_sample_swap_takes_the_cheap_path():
    # A = [a, b], B = [b, a]. symmetric2: the diagonal costs C00 + 2 C11 = 3d, the
    # detour (0,0)->(0,1)->(1,1) costs C00 + C01 + C11 = 2d: three matched pairs.
    a, b = [1.0, 0, 0], [0, 1.0, 0]
    al = align_poses(np.array([a, b]), None, np.array([b, a]), None)
    assert len(al) == 3
    assert al.distance == pytest.approx(2 * 0.5)


# --- M1-M3 ----------------------------------------------------------------------------


def _line(T=30, reverse=False, with_orientation=True):
    s = np.linspace(0, 1, T)
    p = np.outer(1 - s, [-0.4, 0.2, 0.1])  # straight line to the target at 0
    t = s * 2.0
    Q = np.tile(I4, (T, 1))
    v = np.tile(np.array([0.4, -0.2, -0.1]) / 2.0, (T, 1))
    w = np.tile([0.0, 0.0, 0.5], (T, 1))
    V = np.concatenate([v, w], axis=1)
    if reverse:
        p, V = p[::-1], -V
    return Trajectory(t=t, p=p, Q=Q if with_orientation else None,
                      V=V if with_orientation else V[:, :3])


def test_identical_trajectories_give_zero():
    a = _line()
    m = evaluate_pairs([(a, a), (a, a)])
    assert (m.M1, m.M2, m.M3) == (0.0, 0.0, 0.0)
    assert m.n_trajectories == 2 and m.n_samples == 2 * len(a)


def test_reversed_trajectory_gives_known_values():
    # Reversed in time: every velocity is the exact opposite, whatever the alignment,
    # so d_c = 2 (d2 = 2) and d_n = 1 (d3 = 1). Positions: d1 = ½ d_n(p_i, p_j) on the path.
    a, b = _line(), _line(reverse=True)
    c = compare_trajectories(a, b)
    assert c.d2 == pytest.approx(np.full(c.n_samples, 2.0))
    assert c.d3 == pytest.approx(np.full(c.n_samples, 1.0))
    i, j = c.alignment.index1, c.alignment.index2
    np.testing.assert_allclose(c.d1, 0.5 * normalized_distance(a.p[i], b.p[j]))
    m = evaluate_pairs([(a, b)])
    assert m.M2 == pytest.approx(2.0) and m.M3 == pytest.approx(1.0)
    assert 0.0 < m.M1 <= 0.5


def test_two_sample_swap_M1_by_hand():
    # pairs (a,b), (a,a), (b,a) with d_n(a,b) = ½ and equal quaternions: d1 = ¼, 0, ¼
    a, b = [1.0, 0, 0], [0, 1.0, 0]
    V = np.tile([1.0, 0, 0, 0, 0, 0], (2, 1))
    A = Trajectory(t=[0, 1], p=[a, b], Q=[I4, I4], V=V)
    B = Trajectory(t=[0, 1], p=[b, a], Q=[I4, I4], V=V)
    m = evaluate_pairs([(A, B)])
    assert m.M1 == pytest.approx(1 / 6)
    assert m.M2 == 0.0 and m.M3 == 0.0


def test_position_only_variant():
    a, b = _line(with_orientation=False), _line(reverse=True, with_orientation=False)
    m = evaluate_pairs([(a, b)])
    assert m.position_only
    assert m.M2 == pytest.approx(2.0) and m.M3 == pytest.approx(1.0)
    with pytest.raises(HandoverError, match="position-only"):
        compare_trajectories(a, _line())


def test_zero_velocity_samples_give_defined_values_not_nan():
    a = _line()
    V0 = np.zeros_like(a.V)
    rest = Trajectory(t=a.t, p=a.p, Q=a.Q, V=V0)
    m = evaluate_pairs([(rest, rest)])
    assert (m.M2, m.M3) == (0.0, 0.0)
    m = evaluate_pairs([(a, rest)])
    assert m.M2 == pytest.approx(1.0) and m.M3 == pytest.approx(0.5)


traj_arrays = arrays(np.float64, (12, 3), elements=st.floats(-1, 1, allow_nan=False))


@settings(max_examples=40, deadline=None)
@given(traj_arrays, traj_arrays, traj_arrays, traj_arrays, traj_arrays, traj_arrays)
def test_metrics_ranges(p1, p2, r1, r2, v1, v2):
    Q1 = axis_angle_to_quaternion(2 * r1)
    Q2 = axis_angle_to_quaternion(2 * r2)
    V1 = np.concatenate([v1, v1[::-1]], axis=1)
    V2 = np.concatenate([v2, -v2], axis=1)
    t = np.arange(12.0)
    m = evaluate_pairs([(Trajectory(t, p1, Q1, V1), Trajectory(t, p2, Q2, V2))])
    assert 0.0 <= m.M1 <= 1.0
    assert 0.0 <= m.M2 <= 2.0  # d_c of velocities is 1 - cos, up to 2 (module docstring)
    assert 0.0 <= m.M3 <= 1.0
    assert all(np.isfinite([m.M1, m.M2, m.M3]))


def test_bad_trajectories_are_rejected():
    with pytest.raises(HandoverError, match="velocities"):
        Trajectory(t=[0, 1], p=np.zeros((2, 3)), Q=np.tile(I4, (2, 1)), V=np.zeros((2, 3)))
    with pytest.raises(HandoverError, match="non-finite"):
        Trajectory(t=[0, 1], p=[[0, 0, np.nan], [0, 0, 0]], Q=None, V=np.zeros((2, 3)))
    with pytest.raises(HandoverError, match="unit quaternion"):
        Trajectory(t=[0, 1], p=np.zeros((2, 3)), Q=np.ones((2, 4)), V=np.zeros((2, 6)))
    with pytest.raises(HandoverError, match="no trajectories"):
        evaluate_pairs([])
