"""Model files (.npz + JSON header) and the SEDS MATLAB toolbox layout (.mat)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.io import loadmat, savemat
from tolerances import assert_same_bits, assert_within_ulp

from handover_drake.ds import (
    GMRDynamicalSystem,
    export_seds_mat,
    fit_stable_ds,
    fit_unconstrained_gmr,
    import_seds_mat,
    load_model,
)
from handover_drake.ds.model_io import ARRAY_SHAPES, FORMAT_VERSION
from handover_drake.ds.stability import stability_margin
from handover_drake.errors import HandoverError, ModelError


@pytest.fixture(scope="module")
def model():
    rng = np.random.default_rng(7)
    X = rng.uniform(-1, 1, size=(2000, 6))
    A = -np.eye(6) + 0.5 * np.roll(np.eye(6), 1, axis=1)
    Y = X @ A.T * (1 + 0.3 * np.cos(2 * X[:, :1]))
    return fit_stable_ds(X, Y, n_components=3, seed=3, metric="learned")


def test_save_load_predict_is_bit_identical(model, tmp_path, rng):
    path = tmp_path / "sub" / "model.npz"
    model.save(path)
    loaded = load_model(path)
    for name in ARRAY_SHAPES:
        assert_same_bits(getattr(loaded, name), getattr(model, name),
                         why="the arrays written to the model file and read back")
    X = rng.normal(size=(1000, 6)) * 3
    assert_same_bits(loaded.predict(X), model.predict(X),
                     why="the same code on the bits read back from the file")
    assert_same_bits(loaded.predict_one(X[5]), model.predict_one(X[5]),
                     why="the same code on the bits read back from the file")
    assert loaded.info["method"] == "sdp" and loaded.info["n_components"] == 3
    # the margin is recomputed by LAPACK from the bits read back
    assert_within_ulp(loaded.stability_margin(), model.stability_margin())
    with np.load(path) as z:
        header = json.loads(str(z["header"][()]))
    assert header["format_version"] == FORMAT_VERSION and header["dim"] == 6
    assert header["certified"] and header["solver"] == "Clarabel"
    assert header["training"]["n_samples"] == 2000
    assert not any(p.name.startswith(".") for p in path.parent.iterdir())  # no temp left


def test_uncertified_model_round_trips_too(tmp_path, rng):
    X = rng.normal(size=(500, 2))
    gmr = fit_unconstrained_gmr(X, X @ np.array([[0.3, 1], [0, 0.2]]) + 1.0, 2)
    gmr.save(tmp_path / "gmr.npz")
    loaded = load_model(tmp_path / "gmr.npz")
    assert_same_bits(loaded.predict(X), gmr.predict(X),
                     why="the same code on the bits read back from the file")
    assert not loaded.is_stable


def _rewrite(src, dst, change):
    with np.load(src) as z:
        content = {k: z[k] for k in z.files}
    header = json.loads(str(content["header"][()]))
    change(content, header)
    content["header"] = np.array(json.dumps(header))
    np.savez_compressed(dst, **content)


def test_corrupt_truncated_future_or_altered_files_are_rejected(model, tmp_path):
    good = tmp_path / "good.npz"
    model.save(good)
    data = good.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelError, match="corrupt or truncated"):
        load_model(tmp_path / "trunc.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a model at all")
    with pytest.raises(ModelError, match=r"not a handover_drake model.*this file is text"):
        load_model(tmp_path / "junk.npz")
    (tmp_path / "bytes.npz").write_bytes(bytes(range(128, 256)))
    with pytest.raises(ModelError, match=r"not a handover_drake model.*binary data"):
        load_model(tmp_path / "bytes.npz")
    with pytest.raises(ModelError, match="not found"):
        load_model(tmp_path / "missing.npz")

    _rewrite(good, tmp_path / "future.npz", lambda c, h: h.update(format_version=99))
    with pytest.raises(ModelError, match="newer than this package"):
        load_model(tmp_path / "future.npz")

    def unstable(c, h):
        c["gains"] = c["gains"] + 2.0 * np.eye(6)

    _rewrite(good, tmp_path / "altered.npz", unstable)
    with pytest.raises(ModelError, match="does not match"):
        load_model(tmp_path / "altered.npz")

    def unstable_relabelled(c, h):
        unstable(c, h)
        h["stability_margin"] = stability_margin(c["gains"], c["metric"])  # in its metric P

    _rewrite(good, tmp_path / "claims.npz", unstable_relabelled)
    with pytest.raises(ModelError, match="claims a certified stable model"):
        load_model(tmp_path / "claims.npz")

    _rewrite(good, tmp_path / "shape.npz", lambda c, h: h.update(n_components=4))
    with pytest.raises(ModelError, match="shape"):
        load_model(tmp_path / "shape.npz")

    _rewrite(good, tmp_path / "nan.npz", lambda c, h: c["means"].__setitem__((0, 0), np.nan))
    with pytest.raises(ModelError, match="NaN"):
        load_model(tmp_path / "nan.npz")

    np.savez(tmp_path / "other.npz", X=np.zeros(3))
    with pytest.raises(ModelError, match="no header"):
        load_model(tmp_path / "other.npz")


def test_failed_save_leaves_the_old_file(model, tmp_path):
    path = tmp_path / "m.npz"
    model.save(path)
    before = path.read_bytes()
    broken = GMRDynamicalSystem(model.priors, model.means, model.covariances, model.gains,
                                info={"bad": object()})
    with pytest.raises(TypeError):
        broken.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]
    with pytest.raises(HandoverError, match="folder"):
        model.save(tmp_path)


def test_seds_mat_round_trip_is_exact(model, tmp_path, rng):
    path = tmp_path / "model.mat"
    export_seds_mat(model, path)
    content = loadmat(path)
    K, d = model.n_components, model.dim
    assert content["Priors"].shape == (1, K)
    assert content["Mu"].shape == (2 * d, K)
    assert content["Sigma"].shape == (2 * d, 2 * d, K)
    back = import_seds_mat(path)
    for name in ARRAY_SHAPES:
        assert_same_bits(getattr(back, name), getattr(model, name),
                         why="the arrays written to the .mat file and read back")
    X = rng.normal(size=(100, 6))
    assert_same_bits(back.predict(X), model.predict(X),
                     why="the same code on the bits read back from the file")
    # And file -> model -> file keeps Priors, Mu, Sigma exactly.
    export_seds_mat(back, tmp_path / "again.mat")
    again = loadmat(tmp_path / "again.mat")
    for key in ("Priors", "Mu", "Sigma"):
        assert_same_bits(again[key], content[key],
                         why="Priors, Mu and Sigma read from one file and written to the next")


def test_toolbox_file_without_extras_gives_the_toolbox_gmr(model, tmp_path, rng):
    """A file with only Priors/Mu/Sigma (as the MATLAB toolbox writes): GMR A = Σ_Vξ Σ_ξ⁻¹."""
    K = model.n_components
    Sigma = np.transpose(model.joint_covariances(), (1, 2, 0))
    savemat(tmp_path / "toolbox.mat",
            {"Priors": model.priors[None], "Mu": model.joint_means().T, "Sigma": Sigma})
    imported = import_seds_mat(tmp_path / "toolbox.mat")
    assert imported.n_components == K and imported.is_stable
    assert_same_bits(imported.offsets, 0.0, why="offsets that vanish to rounding are set to 0")
    np.testing.assert_allclose(imported.gains, model.gains, rtol=1e-10, atol=1e-12)
    X = rng.normal(size=(100, 6))
    np.testing.assert_allclose(imported.predict(X), model.predict(X), rtol=1e-9, atol=1e-12)
    export_seds_mat(imported, tmp_path / "out.mat")
    out = loadmat(tmp_path / "out.mat")
    assert_same_bits(out["Sigma"], Sigma, why="Sigma read from the file and written back")


def test_bad_mat_files_are_rejected(tmp_path):
    savemat(tmp_path / "a.mat", {"Priors": np.ones((1, 2)) / 2, "Mu": np.zeros((4, 2))})
    with pytest.raises(ModelError, match="lacks the SEDS variable"):
        import_seds_mat(tmp_path / "a.mat")
    savemat(tmp_path / "b.mat", {"Priors": np.ones((1, 2)) / 2, "Mu": np.zeros((4, 2)),
                                 "Sigma": np.zeros((4, 4, 3))})
    with pytest.raises(ModelError, match="Sigma must be"):
        import_seds_mat(tmp_path / "b.mat")
    (tmp_path / "c.mat").write_bytes(b"garbage")
    with pytest.raises(ModelError, match="not a readable"):
        import_seds_mat(tmp_path / "c.mat")


def test_seds_mat_round_trip_of_a_gmr_with_offsets(tmp_path, rng):
    X = rng.normal(size=(600, 2))
    gmr = fit_unconstrained_gmr(X, np.sin(X) + 0.5, 3)
    export_seds_mat(gmr, tmp_path / "gmr.mat")
    back = import_seds_mat(tmp_path / "gmr.mat")
    assert np.abs(back.offsets).max() > 0.1 and not back.is_stable
    for name in ARRAY_SHAPES:
        assert_same_bits(getattr(back, name), getattr(gmr, name),
                         why="the arrays written to the .mat file and read back")


def test_format_1_file_without_a_metric_reads_as_identity(model, tmp_path):
    def as_version_1(c, h):
        del c["metric"]
        h["format_version"] = 1
        h["stability_margin"] = stability_margin(c["gains"])

    model.save(tmp_path / "m.npz")
    _rewrite(tmp_path / "m.npz", tmp_path / "v1.npz", as_version_1)
    back = load_model(tmp_path / "v1.npz")
    assert_same_bits(back.metric, np.eye(6),
                     why="a format-1 file's metric is the identity by construction")
    # a current-format file must carry its metric
    _rewrite(tmp_path / "m.npz", tmp_path / "v2.npz", lambda c, h: c.pop("metric"))
    with pytest.raises(ModelError, match="lacks the array"):
        load_model(tmp_path / "v2.npz")


def test_a_round_trip_through_a_mat_keeps_the_selection_epsilon_and_certificate(tmp_path):
    X = np.random.default_rng(0).normal(size=(400, 2))
    model = fit_stable_ds(X, -X, n_components=2, epsilon=0.05, metric="identity",
                          gating="joint")
    export_seds_mat(model, tmp_path / "m.mat")
    back = import_seds_mat(tmp_path / "m.mat")
    for key in ("selection", "epsilon", "certificate", "method", "n_components"):
        assert json.dumps(back.info[key], sort_keys=True) == json.dumps(
            json.loads(json.dumps(model.info[key], default=float)), sort_keys=True), key
    assert any("read back from the file's handover_drake_header" in n for n in back.info["notes"])
    # a toolbox's own file says what it lacks
    savemat(tmp_path / "toolbox.mat", {"Priors": model.priors[None],
                                       "Mu": model.joint_means().T,
                                       "Sigma": np.transpose(model.joint_covariances(), (1, 2, 0))})
    plain = import_seds_mat(tmp_path / "toolbox.mat")
    assert "selection" not in plain.info
    assert any("selection, ε and certificate are not in it" in n for n in plain.info["notes"])
