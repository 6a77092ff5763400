"""The SYNTHETIC handover demonstrator: geometry, minimum-jerk speed, mirroring, seeding."""

from __future__ import annotations

import numpy as np
import pytest

from handover_drake import geometry
from handover_drake.data import (
    demonstration_state,
    mirror_demonstration,
    start_side,
    synthetic_handovers,
    trim_still,
)
from handover_drake.data.synthetic import RECEIVER_POSITION
from handover_drake.errors import DataError
from handover_drake.geometry import minimum_jerk


@pytest.fixture(scope="module")
def demos():
    return synthetic_handovers(40, seed=7)


def test_seeded_and_documented_as_synthetic(demos):
    again = synthetic_handovers(40, seed=7)
    for a, b in zip(demos, again, strict=True):
        np.testing.assert_allclose(a.p, b.p, atol=1e-12)
        np.testing.assert_allclose(a.Q, b.Q, atol=1e-12)
    other = synthetic_handovers(1, seed=8)[0]
    assert not np.allclose(other.p[0], demos[0].p[0])
    assert all(d.meta["synthetic"] for d in demos)
    import handover_drake.data.synthetic as mod

    assert "SYNTHETIC" in mod.__doc__ and "assumes" in mod.__doc__


def test_starts_spread_over_both_half_spaces_at_handover_distances(demos):
    sides = np.array([start_side(d) for d in demos])
    assert (sides < 0).sum() >= 10 and (sides > 0).sum() >= 10
    for d in demos:
        xi0 = demonstration_state(d)[0]
        assert 0.29 <= np.linalg.norm(xi0[:3]) <= 0.61
        assert xi0[2] < -0.1  # in front of the receiver, on the giver's side
    neg = synthetic_handovers(5, seed=1, sides="negative")
    assert all(start_side(d) < 0 for d in neg)


def test_reach_moves_forward_and_up_to_the_receiver(demos):
    for d in demos:
        xi = demonstration_state(d)
        assert xi[-1, 2] - xi[0, 2] > 0.1  # forward (ẑ toward the receiver)
        assert xi[-1, 1] >= xi[0, 1] - 0.06  # up, or level
        np.testing.assert_allclose(xi[-1], 0.0, atol=5e-3)  # ends at the target
    # in the world: the giver (at the origin) reaches toward the receiver (+X)
    d = demos[0]
    assert np.linalg.norm(d.p[-1] - RECEIVER_POSITION) < np.linalg.norm(d.p[0] - RECEIVER_POSITION)


def test_speed_is_bell_shaped(demos):
    d = trim_still(demos[3])
    speed = np.linalg.norm(np.gradient(d.p, d.t, axis=0), axis=1)
    smooth = np.convolve(speed, np.ones(9) / 9, mode="same")
    k = int(np.argmax(smooth))
    assert 0.3 < k / d.n_samples < 0.7  # peak in the middle
    assert smooth[5] < 0.5 * smooth[k] and smooth[-6] < 0.5 * smooth[k]
    s = minimum_jerk(np.linspace(0, 1, 101))
    assert s[0] == 0 and s[-1] == 1 and np.all(np.diff(s) >= 0)


def test_wrist_rotation_is_coupled_to_travel(demos):
    for d in demos[:10]:
        xi = demonstration_state(d)
        dist = np.linalg.norm(xi[:, :3], axis=1)
        rot = np.linalg.norm(xi[:, 3:], axis=1)
        assert rot[0] > 0.05
        half = int(np.argmin(np.abs(dist - 0.5 * dist[0])))  # halfway along the travel
        assert 0.15 * rot[0] < rot[half] < 0.85 * rot[0]


def test_mirror_symmetry_holds_by_construction():
    """A reach from x̂ > 0 is the mirror image of one from x̂ < 0 (before noise)."""
    kw = dict(noise_position=0.0, noise_angle=0.0)
    pos = synthetic_handovers(3, seed=11, sides="positive", **kw)
    neg = synthetic_handovers(3, seed=11, sides="negative", **kw)
    for a, b in zip(pos, neg, strict=True):
        m = mirror_demonstration(b)
        np.testing.assert_allclose(a.p, m.p, atol=1e-9)
        np.testing.assert_allclose(np.abs(np.sum(a.Q * m.Q, axis=1)), 1.0, atol=1e-9)


def test_noise_levels():
    clean = synthetic_handovers(1, seed=2, noise_position=0.0, noise_angle=0.0)[0]
    noisy = synthetic_handovers(1, seed=2)[0]
    dp = noisy.p - clean.p
    assert 2e-4 < dp.std() < 1e-3
    ang = np.linalg.norm(geometry.orientation_error(noisy.Q, clean.Q), axis=1) * 2
    assert np.median(ang) < np.deg2rad(0.5)


def test_bad_options():
    with pytest.raises(DataError, match="positive integer"):
        synthetic_handovers(0)
    with pytest.raises(DataError, match="sides must be"):
        synthetic_handovers(2, sides="left")
    with pytest.raises(DataError, match="no start position"):
        synthetic_handovers(1, distance=(2.0, 3.0))
