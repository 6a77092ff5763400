"""The pose geometry of the paper: appendix identities, the DS state, reflections, twists."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from handover_drake import geometry as g
from handover_drake.errors import HandoverError

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@st.composite
def unit_quaternions(draw):
    q = draw(arrays(float, 4, elements=finite))
    n = np.linalg.norm(q)
    if n < 1e-3:
        q = np.array([1.0, 0.0, 0.0, 0.0])
        n = 1.0
    return q / n


positions = arrays(float, 3, elements=st.floats(-2.0, 2.0, allow_nan=False))


def random_quaternions(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# --- appendix identities ----------------------------------------------------------


@given(unit_quaternions())
def test_jacobian_is_orthogonal_to_q(Q):
    """J_Qᵀ Q = 0 (from eq. 24 and 29)."""
    np.testing.assert_allclose(g.quaternion_jacobian(Q).T @ Q, 0.0, atol=1e-12)


@given(unit_quaternions())
def test_identity_decomposition(Q):
    """I₄ = J_Q J_Qᵀ + Q Qᵀ (proof of Theorem 1)."""
    J = g.quaternion_jacobian(Q)
    np.testing.assert_allclose(J @ J.T + np.outer(Q, Q), np.eye(4), atol=1e-12)


@given(unit_quaternions(), unit_quaternions())
def test_orientation_error_forms_agree(Q, Q_d):
    """e_o from (31) = (32) = (33), on the hemisphere where Δη ≥ 0."""
    raw = g.quaternion_product(Q, g.quaternion_inverse(Q_d))
    if not np.allclose(g.canonical_hemisphere(raw), raw):
        Q_d = -Q_d  # (32) and (33) take Q_d as given: put it on the chosen hemisphere
    e31 = g.orientation_error(Q, Q_d)
    np.testing.assert_allclose(e31, g.orientation_error_jacobian_form(Q, Q_d), atol=1e-12)
    np.testing.assert_allclose(e31, g.orientation_error_difference_form(Q, Q_d), atol=1e-12)


@given(unit_quaternions(), unit_quaternions())
def test_orientation_error_is_vector_part_of_error_quaternion(Q, Q_d):
    """e_o = Δε with ΔQ = Q * Q_d⁻¹ (eq. 27, 31)."""
    dq = g.quaternion_error(Q, Q_d)
    assert dq[0] >= -g.HALF_TURN_TOLERANCE
    np.testing.assert_allclose(g.orientation_error(Q, Q_d), dq[1:], atol=1e-12)


@given(unit_quaternions(), unit_quaternions())
def test_orientation_error_same_for_q_and_minus_q(Q, Q_d):
    """Q and −Q are one rotation: the hemisphere choice gives them one e_o."""
    e = g.orientation_error(Q, Q_d)
    np.testing.assert_allclose(g.orientation_error(-Q, Q_d), e, atol=1e-12)
    np.testing.assert_allclose(g.orientation_error(Q, -Q_d), e, atol=1e-12)


@given(unit_quaternions(), unit_quaternions())
def test_error_quaternion_is_identity_iff_same_rotation(Q, Q_d):
    """ΔQ = [1, 0, 0, 0] iff R = R_d (note after eq. 27)."""
    np.testing.assert_allclose(g.quaternion_error(Q, Q), [1, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(g.quaternion_error(-Q, Q), [1, 0, 0, 0], atol=1e-12)
    # How far apart the rotations are, from the matrices alone (‖R − R_d‖ ≈ the angle for
    # small angles); pairs in the grey zone between the two tolerances are not judged.
    gap = np.abs(g.quaternion_to_rotation_matrix(Q) - g.quaternion_to_rotation_matrix(Q_d)).max()
    assume(gap < 1e-12 or gap > 1e-6)
    is_identity = np.allclose(g.quaternion_error(Q, Q_d), [1, 0, 0, 0], atol=1e-9)
    assert (gap < 1e-12) == is_identity


@given(unit_quaternions(), unit_quaternions())
def test_product_matches_rotation_matrices(Q1, Q2):
    """Q1 * Q2 is the rotation R1 R2 (eq. 26); Q * Q⁻¹ is the identity (eq. 25)."""
    R = g.quaternion_to_rotation_matrix
    np.testing.assert_allclose(R(g.quaternion_product(Q1, Q2)), R(Q1) @ R(Q2), atol=1e-12)
    np.testing.assert_allclose(
        g.quaternion_product(Q1, g.quaternion_inverse(Q1)), [1, 0, 0, 0], atol=1e-12
    )


def test_quaternion_rate_matches_finite_difference(rng):
    """Q̇ = ½ J_Q ω (eq. 29) for ω in the inertial frame."""
    Q = random_quaternions(rng, 20)
    omega = rng.normal(size=(20, 3))
    h = 1e-6
    Q_next = g.quaternion_product(g.axis_angle_to_quaternion(h * omega), Q)
    np.testing.assert_allclose((Q_next - Q) / h, g.quaternion_rate(Q, omega), atol=1e-5)


def test_rotation_matrix_round_trip_is_scalar_first(rng):
    Q = g.canonical_hemisphere(random_quaternions(rng, 50))
    R = g.quaternion_to_rotation_matrix(Q)
    np.testing.assert_allclose(g.rotation_matrix_to_quaternion(R), Q, atol=1e-12)
    # 90° about z, scalar first: [cos 45°, 0, 0, sin 45°].
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(g.rotation_matrix_to_quaternion(Rz), [2**-0.5, 0, 0, 2**-0.5])


@given(positions, unit_quaternions(), positions, unit_quaternions())
@settings(max_examples=60)
def test_single_pose_fast_paths_equal_batch_paths(p, Q, p_d, Q_d):
    """The one-pose code paths (used in control loops) agree with the vectorised ones."""
    assume(abs(g.quaternion_error(Q, Q_d)[0]) > 1e-9)
    one = lambda a: a[None]  # noqa: E731
    pairs = [
        (g.quaternion_product(Q, Q_d), g.quaternion_product(one(Q), one(Q_d))),
        (g.orientation_error(Q, Q_d), g.orientation_error(one(Q), one(Q_d))),
        (g.target_frame_state(p, Q, p_d, Q_d), g.target_frame_state(*map(one, (p, Q, p_d, Q_d)))),
        (g.quaternion_to_rotation_matrix(Q), g.quaternion_to_rotation_matrix(one(Q))),
        (g.axis_angle_to_quaternion(p), g.axis_angle_to_quaternion(one(p))),
        (g.quaternion_to_axis_angle(Q), g.quaternion_to_axis_angle(one(Q))),
        (g.canonical_hemisphere(Q), g.canonical_hemisphere(one(Q))),
    ]
    for single, batch in pairs:
        np.testing.assert_allclose(single, batch[0], atol=1e-12)


# --- the DS state -------------------------------------------------------------------


@given(positions, unit_quaternions())
@settings(max_examples=50)
def test_state_is_zero_at_target(p, Q):
    np.testing.assert_allclose(g.pose_error(p, Q, p, Q), 0.0, atol=1e-12)
    np.testing.assert_allclose(g.target_frame_state(p, Q, p, Q), 0.0, atol=1e-12)


def test_target_frame_state_is_rotated_world_state(rng):
    """In the target frame p̂ = R_dᵀ p̃ and e_o rotates with R_d (Algorithm 1, step 1)."""
    p, p_d = rng.normal(size=(30, 3)), rng.normal(size=(30, 3))
    Q, Q_d = random_quaternions(rng, 30), random_quaternions(rng, 30)
    R_d = g.quaternion_to_rotation_matrix(Q_d)
    xi_hat = g.target_frame_state(p, Q, p_d, Q_d)
    xi = g.pose_error(p, Q, p_d, Q_d)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R_d, xi_hat[:, :3]), xi[:, :3], atol=1e-12)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R_d, xi_hat[:, 3:]), xi[:, 3:], atol=1e-12)


def test_pose_error_is_position_error_and_eq31():
    p, p_d = np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.5, 0.5])
    half = np.pi / 8  # 45° about x
    Q = np.array([np.cos(half), np.sin(half), 0.0, 0.0])
    xi = g.pose_error(p, Q, p_d, [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(xi, [0.5, 1.5, 2.5, np.sin(half), 0.0, 0.0])


# --- reflections --------------------------------------------------------------------


def test_householder_yz_plane():
    """H([1, 0, 0]) = diag(−1, 1, 1) (section 3.1)."""
    np.testing.assert_allclose(g.householder([1.0, 0.0, 0.0]), np.diag([-1.0, 1.0, 1.0]))
    n = np.array([1.0, 2.0, -0.5])
    H = g.householder(n)
    np.testing.assert_allclose(H @ H, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(H), -1.0)


def test_twist_reflection_rules():
    """v_m = [−vx, vy, vz] (eq. 15), ω_m = [ωx, −ωy, −ωz] (eq. 16)."""
    V = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    np.testing.assert_allclose(g.mirror_twist(V), [-1, 2, 3, 4, -5, -6])


def test_mirror_rotation_follows_algorithm_1():
    """Step 2 negates R(1,2), R(1,3), R(2,1), R(3,1) (1-based) and nothing else."""
    R = g.quaternion_to_rotation_matrix(g.axis_angle_to_quaternion([0.3, -0.7, 1.1]))
    expected = R.copy()
    for i, j in [(0, 1), (0, 2), (1, 0), (2, 0)]:
        expected[i, j] *= -1
    np.testing.assert_allclose(g.mirror_rotation(R), expected, atol=1e-12)


@given(positions, unit_quaternions())
def test_mirrored_pose_is_proper_and_involutive(p, Q):
    R = g.quaternion_to_rotation_matrix(Q)
    Rm = g.mirror_rotation(R)
    assert np.isclose(np.linalg.det(Rm), 1.0)
    np.testing.assert_allclose(Rm.T @ Rm, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(g.mirror_rotation(Rm), R, atol=1e-12)
    p_m, Q_m = g.mirror_pose(p, Q)
    np.testing.assert_allclose(g.quaternion_to_rotation_matrix(Q_m), Rm, atol=1e-12)
    p_mm, Q_mm = g.mirror_pose(p_m, Q_m)
    np.testing.assert_allclose(p_mm, p, atol=1e-12)
    np.testing.assert_allclose(Q_mm, Q, atol=1e-12)


@given(positions, unit_quaternions())
def test_mirrored_state_is_state_of_mirrored_pose(p, Q):
    """ξ of the mirrored pose = mirror of ξ, with e_o a pseudovector.

    (Away from exact half turns, where the sign of e_o is a convention.)
    """
    assume(abs(Q[0]) > 1e-9)
    p_m, Q_m = g.mirror_pose(p, Q)
    xi = g.target_frame_state(p, Q, np.zeros(3), g.IDENTITY_QUATERNION)
    xi_m = g.target_frame_state(p_m, Q_m, np.zeros(3), g.IDENTITY_QUATERNION)
    np.testing.assert_allclose(xi_m, g.mirror_state(xi), atol=1e-12)


def test_twist_of_mirrored_sequence_is_mirrored_twist(rng):
    """Differentiating a mirrored pose sequence gives the mirrored twists (eq. 15-16)."""
    t = np.cumsum(rng.uniform(0.005, 0.02, size=60))
    p = np.cumsum(rng.normal(scale=0.01, size=(60, 3)), axis=0)
    Q = g.make_sign_continuous(
        g.axis_angle_to_quaternion(np.cumsum(rng.normal(scale=0.05, size=(60, 3)), axis=0))
    )
    p_m, Q_m = g.mirror_pose(p, Q)
    np.testing.assert_allclose(
        g.twists_from_poses(t, p_m, Q_m), g.mirror_twist(g.twists_from_poses(t, p, Q)), atol=1e-9
    )


# --- twists from sampled poses ------------------------------------------------------


@given(
    arrays(float, 3, elements=st.floats(-1, 1)),
    arrays(float, 3, elements=st.floats(-3, 3)),
    unit_quaternions(),
)
@settings(max_examples=40)
def test_constant_twist_is_recovered(v, omega, Q0):
    """v ≈ Δp/Δt and ω from the axis-angle of R(t₂)R(t₁)ᵀ (section 4.1) are exact here."""
    t = np.linspace(0.0, 1.0, 51)
    p = t[:, None] * v
    Q = g.quaternion_product(g.axis_angle_to_quaternion(t[:, None] * omega), Q0)
    V = g.twists_from_poses(t, p, Q)
    assert V.shape == (50, 6)
    np.testing.assert_allclose(V[:, :3], np.broadcast_to(v, (50, 3)), atol=1e-9)
    np.testing.assert_allclose(V[:, 3:], np.broadcast_to(omega, (50, 3)), atol=1e-7)


def test_moving_average_smooths_and_keeps_constants(rng):
    x = np.ones((40, 6)) * 3.0
    np.testing.assert_allclose(g.moving_average(x, 5), x)
    noisy = np.sin(np.linspace(0, 3, 200))[:, None] + rng.normal(scale=0.1, size=(200, 1))
    smooth = g.moving_average(noisy, 9)
    assert smooth.shape == noisy.shape
    assert np.std(np.diff(smooth[:, 0])) < 0.5 * np.std(np.diff(noisy[:, 0]))
    np.testing.assert_allclose(g.moving_average(noisy, 1), noisy)


def test_integrate_pose_stays_on_unit_sphere(rng):
    p, Q = np.zeros(3), g.IDENTITY_QUATERNION
    for _ in range(1000):
        p, Q = g.integrate_pose(p, Q, rng.normal(size=6), 0.05)
    assert abs(np.linalg.norm(Q) - 1.0) < 1e-12


# --- bad input ----------------------------------------------------------------------


def test_non_unit_quaternion_is_rejected():
    with pytest.raises(HandoverError, match="not a unit quaternion"):
        g.as_unit_quaternions([[1, 0, 0, 0], [1.0, 0.5, 0, 0]])


def test_non_finite_values_are_rejected():
    with pytest.raises(HandoverError, match="non-finite"):
        g.as_unit_quaternions([np.nan, 0, 0, 1])
    with pytest.raises(HandoverError, match="non-finite"):
        g.as_vectors([[0, 0, np.inf]], "positions")


def test_wrong_shapes_are_rejected():
    with pytest.raises(HandoverError, match=r"shape \(\.\.\., 4\)"):
        g.as_unit_quaternions([1, 0, 0])
    with pytest.raises(HandoverError, match=r"twists_from_poses needs t \(N,\), p \(N, 3\), Q"):
        g.twists_from_poses([0, 1, 2], np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (3, 1)))
    with pytest.raises(HandoverError, match="proper rotation"):
        g.as_rotation_matrices(np.diag([-1.0, 1.0, 1.0]))


def test_non_increasing_time_stamps_are_rejected():
    Q = np.tile([1.0, 0, 0, 0], (3, 1))
    with pytest.raises(HandoverError, match="not strictly increasing"):
        g.twists_from_poses([0.0, 0.1, 0.1], np.zeros((3, 3)), Q)
    with pytest.raises(HandoverError, match="positive integer"):
        g.moving_average(np.zeros((4, 2)), 0)
    with pytest.raises(HandoverError, match="zero"):
        g.householder([0.0, 0.0, 0.0])
