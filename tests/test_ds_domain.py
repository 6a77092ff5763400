"""The model's domain: GMM log-density of a state against the training states' 1st percentile."""

from __future__ import annotations

import numpy as np
import pytest

from handover_drake.data.preprocessing import make_training_set
from handover_drake.data.presets import PRESETS, preset_demonstrations
from handover_drake.ds import PoseDS, load_model
from handover_drake.ds.pose_ds import (
    DOMAIN_INFO_KEY,
    domain_threshold,
    outside_domain,
    state_log_density,
)
from handover_drake.resources import default_model_path

MODEL = load_model(default_model_path())


def test_log_density_is_the_mixtures():
    from scipy.stats import multivariate_normal

    X = np.random.default_rng(0).normal(scale=0.3, size=(20, 6))
    ref = np.log(sum(
        MODEL.priors[k] * multivariate_normal(MODEL.means[k], MODEL.covariances[k]).pdf(X)
        for k in range(MODEL.n_components)))
    np.testing.assert_allclose(state_log_density(MODEL, X), ref, rtol=1e-10)


def test_shipped_threshold_is_the_training_states_1st_percentile():
    train, test = preset_demonstrations("default", seed=0)
    ts = make_training_set(train, test, filter_window=PRESETS["default"]["filter_window"])
    thr = domain_threshold(MODEL, ts.X_train)
    assert MODEL.info[DOMAIN_INFO_KEY] == pytest.approx(thr, rel=1e-9)
    assert domain_threshold(MODEL) == MODEL.info[DOMAIN_INFO_KEY]
    inside = ~outside_domain(PoseDS(MODEL), ts.X_train)
    assert inside.mean() == pytest.approx(0.99, abs=0.002)
    # the test demonstrations (both sides, mirrored in by the check) are mostly inside
    assert (~outside_domain(PoseDS(MODEL), ts.X_test)).mean() > 0.95


def test_far_states_are_outside_and_mirrored_states_inside():
    pds = PoseDS(MODEL)
    far = np.array([[0.0, 0.0, -2.0, 0, 0, 0], [0.0, 1.5, -0.3, 0, 0, 0],
                    [0.0, 0.0, 0.6, 0, 0, 0], [-0.2, -0.1, -0.4, 0.6, 0.0, 0.0]])
    assert outside_domain(pds, far).all()
    near = np.array([[-0.45, -0.1, -0.5, 0.0, 0.0, -0.1]])
    mirrored = near * np.array([-1, 1, 1, 1, -1, -1])
    assert not outside_domain(pds, near).any()
    assert not outside_domain(pds, mirrored).any()
    # without mirroring, the untrained side lies outside
    assert outside_domain(PoseDS(MODEL, mirroring="off"), mirrored).all()


def test_threshold_of_a_model_without_one_is_estimated_from_its_mixture():
    import copy

    bare = copy.copy(MODEL)
    bare.info = {k: v for k, v in MODEL.info.items() if k != DOMAIN_INFO_KEY}
    est = domain_threshold(bare, n_samples=20000, seed=0)
    assert est == domain_threshold(bare, n_samples=20000, seed=0)  # seeded
    # The mixture is broader than the training states (its covariance floor of 1e-2), so
    # its own 1st percentile is more permissive than theirs; far states stay outside.
    assert est < MODEL.info[DOMAIN_INFO_KEY]
    far = np.array([[0.0, 0.0, -2.0, 0, 0, 0], [0.0, 0.0, 0.6, 0, 0, 0]])
    assert outside_domain(PoseDS(bare), far, est).all()
