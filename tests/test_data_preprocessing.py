"""Preprocessing of section 4.1: target frame, twists, trimming, resampling, half-space split."""

from __future__ import annotations

import numpy as np
import pytest

from handover_drake import geometry
from handover_drake.data import (
    Demonstration,
    demonstration_state,
    demonstration_twists,
    giver_target_pose,
    load_demonstrations,
    load_training_set,
    make_training_set,
    mirror_demonstration,
    resample,
    split_half_space,
    start_side,
    synthetic_handovers,
    training_pairs,
    trim_still,
)
from handover_drake.errors import DataError


def random_pose(rng):
    return rng.normal(size=3), geometry.axis_angle_to_quaternion(rng.normal(size=3))


def test_giver_target_pose_is_receiver_frame_rotated_about_y(rng):
    p_r, q_r = random_pose(rng)
    offset = np.array([0.02, -0.01, 0.05])
    p_d, q_d = giver_target_pose(p_r, q_r, offset)
    R_r = geometry.quaternion_to_rotation_matrix(q_r)
    R_d = geometry.quaternion_to_rotation_matrix(q_d)
    np.testing.assert_allclose(R_d, R_r @ np.diag([-1.0, 1.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(p_d, p_r + R_r @ offset, atol=1e-12)
    with pytest.raises(DataError, match="target offset must be 3 finite numbers"):
        giver_target_pose(p_r, q_r, (0.0, 1.0))


def test_constant_twist_is_recovered_in_the_target_frame(rng):
    v = np.array([0.2, -0.1, 0.3])
    w = np.array([0.4, 0.1, -0.5])
    t = np.linspace(0.0, 2.0, 201)
    p0, q0 = random_pose(rng)
    p = p0 + np.outer(t, v)
    Q = geometry.quaternion_product(geometry.axis_angle_to_quaternion(np.outer(t, w)), q0)
    p_d, q_d = random_pose(rng)
    demo = Demonstration(t=t, p=p, Q=Q, target_p=p_d, target_Q=q_d)
    V_hat = demonstration_twists(demo, filter_window=7)
    R_d = geometry.quaternion_to_rotation_matrix(q_d)
    assert V_hat.shape == (200, 6)
    np.testing.assert_allclose(V_hat[:, :3], np.tile(R_d.T @ v, (200, 1)), atol=1e-9)
    np.testing.assert_allclose(V_hat[:, 3:], np.tile(R_d.T @ w, (200, 1)), atol=1e-9)
    # position-only data gives the linear part
    pos = Demonstration(t=t, p=p, Q=None, target_p=p_d, target_Q=q_d)
    np.testing.assert_allclose(demonstration_twists(pos), V_hat[:, :3], atol=1e-9)


def test_state_is_zero_where_the_demonstration_reaches_the_target(rng):
    p_r, q_r = random_pose(rng)
    p_d, q_d = giver_target_pose(p_r, q_r, (0.0, 0.0, 0.04))
    t = np.linspace(0, 1, 50)
    s = t[:, None] ** 2
    start = p_d + rng.normal(size=3) * 0.3
    rv = rng.normal(size=3) * 0.5
    p = (1 - s) * start + s * p_d
    Q = geometry.quaternion_product(geometry.axis_angle_to_quaternion((1 - s) * rv), q_d)
    demo = Demonstration(t=t, p=p, Q=Q, target_p=p_d, target_Q=q_d)
    xi = demonstration_state(demo)
    np.testing.assert_allclose(xi[-1], 0.0, atol=1e-12)
    assert np.linalg.norm(xi[0, :3]) == pytest.approx(np.linalg.norm(start - p_d))
    # the same with a moving receiver: the state follows the per-sample target
    moving = Demonstration(t=t, p=p + t[:, None], Q=Q, target_p=p_d + t[:, None], target_Q=q_d)
    np.testing.assert_allclose(demonstration_state(moving), xi, atol=1e-12)


def test_trim_still_drops_the_still_ends():
    demo = synthetic_handovers(1, seed=3)[0]
    trimmed = trim_still(demo)
    assert trimmed.n_samples < demo.n_samples
    speed = np.linalg.norm(np.diff(trimmed.p, axis=0), axis=1) / np.diff(trimmed.t)
    assert speed[0] < 0.2 * speed.max() and speed[-1] < 0.2 * speed.max()
    # the still periods (0.1-0.3 s each) are gone, up to a few samples
    assert trimmed.duration < demo.duration - 0.15
    assert trimmed.duration > demo.meta["duration_reach"] * 0.7


def test_resample_keeps_the_motion():
    demo = synthetic_handovers(1, seed=1)[0]
    r = resample(demo, 40.0)
    assert r.sample_rate == pytest.approx(40.0)
    idx = np.searchsorted(demo.t, r.t[5])
    np.testing.assert_allclose(r.p[5], demo.p[idx], atol=0.01)
    dots = np.abs(np.sum(r.Q[5] * demo.Q[idx]))
    assert dots > 0.999
    with pytest.raises(DataError, match="leaves"):
        resample(demo, 1.0)


def test_half_space_split_sends_mirrored_copies_to_the_other_side():
    originals = synthetic_handovers(6, seed=5, sides="negative")
    mirrored = [mirror_demonstration(d) for d in originals]
    assert all(start_side(d) < 0 for d in originals)
    assert all(start_side(d) > 0 for d in mirrored)
    demos = [d for pair in zip(originals, mirrored, strict=True) for d in pair]
    train, test = split_half_space(demos, n_train=6, seed=0)
    assert {id(d) for d in train} == {id(d) for d in originals}
    assert {id(d) for d in test} == {id(d) for d in mirrored}
    # mirrored states and twists are the reflections (eq. 12, 14-16) of the originals'
    X, Y = training_pairs(train)
    Xm, Ym = training_pairs(test)
    np.testing.assert_allclose(Xm, geometry.mirror_state(X), atol=1e-9)
    np.testing.assert_allclose(Ym, geometry.mirror_twist(Y), atol=1e-6)
    # the mirrored hand frames are proper rotations
    R = geometry.quaternion_to_rotation_matrix(mirrored[0].Q)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)


def test_split_errors_and_seeding():
    demos = synthetic_handovers(8, seed=2, sides="positive")
    with pytest.raises(DataError, match="no demonstration starts in the training half-space"):
        split_half_space(demos)
    a, _ = split_half_space(demos, half_space=False, seed=4)
    b, _ = split_half_space(demos, half_space=False, seed=4)
    assert [d.source for d in a] == [d.source for d in b] and len(a) == 4
    with pytest.raises(DataError, match="n_train = 8"):
        split_half_space(demos, n_train=8, half_space=False)


def test_training_set_from_synthetic_demonstrations():
    demos = [trim_still(d) for d in synthetic_handovers(10, seed=0)]
    train, test = split_half_space(demos, n_train=3, seed=1)
    ts = make_training_set(train, test, filter_window=5)
    assert ts.X_train.shape[1] == 6 and ts.Y_train.shape == ts.X_train.shape
    assert ts.info["n_demos_train"] == 3 and ts.info["n_demos_test"] == 7
    assert ts.X_train.shape[0] == sum(d.n_samples - 1 for d in train)
    # the training pairs all start from the training half-space
    starts = np.cumsum([0] + [d.n_samples - 1 for d in train])[:-1]
    assert np.all(ts.X_train[starts, 0] < 0)
    # velocities point mostly toward the target (a reach, not noise)
    cos = -np.sum(ts.X_train[:, :3] * ts.Y_train[:, :3], 1) / (
        np.linalg.norm(ts.X_train[:, :3], axis=1) * np.linalg.norm(ts.Y_train[:, :3], axis=1)
    )
    assert np.median(cos) > 0.8


def test_load_training_set_on_real_kth_sample(repo_data):
    folder = repo_data / "kth_handover_sample" / "sample_2023"
    # the giver starts on the x̂ > 0 side of this taker's hand: not a training demonstration
    with pytest.raises(DataError, match="no demonstration starts in the training half-space"):
        load_training_set(folder, "kth")
    ts = load_training_set(folder, "kth", half_space=False)
    assert ts.dim == 6 and ts.info["n_demos_train"] == 1 and ts.X_test.shape == (0, 6)
    (demo,) = ts.demos_train
    # cut where the wrists are closest (frame 421 of the recording), offset estimated
    assert demo.t[-1] == pytest.approx(421 / 120)
    np.testing.assert_allclose(demonstration_state(demo)[-1, :3], 0.0, atol=1e-12)
    assert 0.35 < np.linalg.norm(ts.info["target_offset_estimated"]) < 0.45
    with pytest.raises(DataError, match="unknown preprocessing option"):
        load_training_set(folder, "kth", windo=3)


def test_load_training_set_on_real_stl_handovers(repo_data):
    ts = load_training_set(repo_data / "stl_kth_handovers", "stl", seed=0, n_train=100)
    assert ts.dim == 3
    assert ts.info["n_demos_train"] == 100 and ts.info["n_demos_test"] == 788
    # the estimated constant offset: the giver's wrist ends about 0.35 m from the taker's
    delta = np.array(ts.info["target_offset_estimated"])
    assert 0.25 < np.linalg.norm(delta) < 0.45
    ends = np.array([demonstration_state(d)[-1] for d in ts.demos_train + ts.demos_test])
    np.testing.assert_allclose(ends.mean(axis=0), 0.0, atol=1e-9)
    assert np.all(np.isfinite(ts.X_train)) and np.all(np.isfinite(ts.Y_train))
    # an explicit offset (recording frame) is used as given
    fixed = load_training_set(repo_data / "stl_kth_handovers", "stl", seed=0, n_train=100,
                              target_offset=tuple(delta))
    np.testing.assert_allclose(fixed.X_train, ts.X_train, atol=1e-12)
    with pytest.raises(DataError, match="target_offset must be 3 numbers or 'final_mean'"):
        load_training_set(repo_data / "stl_kth_handovers", "stl", target_offset="mean")


def test_finite_difference_velocity_matches_the_recorded_velocity(repo_data):
    """The STL files carry Kalman-filtered velocities: the twists of section 4.1 agree in
    direction. (Their magnitude is 13-26 % larger than the derivative of the files' own
    positions, measured on these files: the filter's velocity state is not the derivative
    of its position state; the twists here follow the positions.)"""
    from handover_drake.data.loaders import csv_files, read_numeric_csv

    files = csv_files(repo_data / "stl_kth_handovers" / "learning_data")[:20]
    assert len(files) == 20
    for f in files:
        (d,) = load_demonstrations(f, "stl")
        header, data = read_numeric_csv(f)
        v_file = data[:, [header.index(f"d{a}_giver_RHand") for a in "xyz"]]
        v_mid = 0.5 * (v_file[:-1] + v_file[1:])  # forward differences sit between samples
        v = demonstration_twists(d, filter_window=1)
        speed, speed_file = np.linalg.norm(v, axis=1), np.linalg.norm(v_mid, axis=1)
        moving = (speed_file > 0.2) & (speed > 0.0)
        cos = np.sum(v * v_mid, axis=1)[moving] / (speed * speed_file)[moving]
        assert np.median(cos) > 0.97, f.name
        ratio = np.median(speed[moving] / speed_file[moving])
        assert 0.6 < ratio < 1.05, f.name
        # and the positions are recovered by integrating the twists
        p = d.p[0] + np.concatenate([[np.zeros(3)], np.cumsum(v * np.diff(d.t)[:, None], 0)])
        np.testing.assert_allclose(p, d.p, atol=1e-9)
