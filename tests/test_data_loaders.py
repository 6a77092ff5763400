"""Loaders on the real recordings shipped in data/ (compressed and plain), and on bad files."""

from __future__ import annotations

import gzip
import shutil

import numpy as np
import pytest
import scipy.io
from tolerances import assert_same_bits

from handover_drake import geometry
from handover_drake.data import load_demonstrations
from handover_drake.data.demonstration import RECEIVER_TO_TARGET
from handover_drake.data.loaders import csv_files, read_bone_pose, write_csv
from handover_drake.errors import DataError

# ---------------------------------------------------------------------------
# Real files
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def kth_folder(repo_data):
    return repo_data / "kth_handover_sample" / "sample_2023"


def test_kth_sample_counts_rate_duration(kth_folder):
    (demo,) = load_demonstrations(kth_folder, "kth")
    assert demo.n_samples == 801
    assert demo.sample_rate == pytest.approx(120.0)
    assert demo.duration == pytest.approx(800 / 120)
    assert demo.dim == 6 and demo.moving_target
    assert "giver_RHand" in demo.source


def test_kth_parent_folder_is_searched(kth_folder):
    demos = load_demonstrations(kth_folder.parent, "kth")
    assert len(demos) == 1 and demos[0].n_samples == 801


def test_kth_scalar_last_comes_out_scalar_first_and_continuous(kth_folder):
    (demo,) = load_demonstrations(kth_folder, "kth")
    raw = np.loadtxt(kth_folder / "giver_RHand_pose_saved.csv.gz", delimiter=",", skiprows=1)
    # same rotation as the file's (x, y, z, w) columns, up to sign
    np.testing.assert_allclose(np.abs(np.sum(demo.Q * raw[:, [6, 3, 4, 5]], axis=1)), 1.0,
                               atol=1e-6)
    assert np.all(np.sum(demo.Q[1:] * demo.Q[:-1], axis=1) > 0.9)
    # the README's check: with scalar-last order the hand's offset in the forearm frame
    # is constant (it is a rigid bone chain); read scalar-first it would wander
    p_f, q_f = read_bone_pose(kth_folder / "giver_RFArm_pose_saved.csv.gz")
    rel = np.einsum("nji,nj->ni", geometry.quaternion_to_rotation_matrix(q_f), demo.p - p_f)
    assert rel.std(axis=0)[1:].max() < 1e-3 and rel.std(axis=0).max() < 0.02
    wrong = np.einsum("nji,nj->ni", geometry.quaternion_to_rotation_matrix(
        np.loadtxt(kth_folder / "giver_RFArm_pose_saved.csv.gz", delimiter=",", skiprows=1)[:, 3:]
    ), demo.p - p_f)
    assert wrong.std(axis=0).max() > 0.05


def test_kth_target_is_taker_hand_rotated_about_y(kth_folder):
    (demo,) = load_demonstrations(kth_folder, "kth", target_offset=(0.0, 0.0, 0.1))
    p_t, q_t = read_bone_pose(kth_folder / "taker_RHand_pose_saved.csv.gz")
    R_t = geometry.quaternion_to_rotation_matrix(q_t / np.linalg.norm(q_t, axis=1)[:, None])
    R_d = demo.target_rotations()
    np.testing.assert_allclose(R_d[:, :, 1], R_t[:, :, 1], atol=1e-6)  # y kept
    np.testing.assert_allclose(R_d[:, :, 0], -R_t[:, :, 0], atol=1e-6)  # x, z reversed
    np.testing.assert_allclose(R_d[:, :, 2], -R_t[:, :, 2], atol=1e-6)
    np.testing.assert_allclose(demo.target_p, p_t + 0.1 * R_t[:, :, 2], atol=1e-9)


def test_stl_handovers_counts_and_rate(repo_data):
    demos = load_demonstrations(repo_data / "stl_kth_handovers", "stl")
    assert len(demos) == 888
    assert {d.n_samples for d in demos} == {80}  # 81 rows with the header
    rates = np.array([d.sample_rate for d in demos])
    np.testing.assert_allclose(rates, 24.0, rtol=1e-6)
    np.testing.assert_allclose([d.duration for d in demos], 79 / 24, rtol=1e-6)
    d = demos[0]
    assert d.Q is None and d.target_Q is None and d.dim == 3 and d.moving_target
    # both hands move: the taker's hand travels too
    assert np.linalg.norm(d.target_p[-1] - d.target_p[0]) > 0.02
    assert np.linalg.norm(d.p[-1] - d.p[0]) > 0.1


def test_stl_single_file_and_offset(repo_data):
    folder = repo_data / "stl_kth_handovers" / "learning_data"
    f = csv_files(folder)[0]
    assert f.name == "P10_S1_handover_10.csv.gz"
    (a,) = load_demonstrations(f, "stl")
    (b,) = load_demonstrations(f, "stl", target_offset=(-0.3, 0.0, 0.0))
    np.testing.assert_allclose(b.target_p - a.target_p, [[-0.3, 0.0, 0.0]] * 80)


def test_robottasks_centimetres_become_metres(repo_data):
    demos = load_demonstrations(repo_data / "robottasks", "robottasks")
    assert len(demos) == 4 * 9
    assert {d.n_samples for d in demos} == {1000}
    raw = np.load(repo_data / "robottasks" / "bottle2shelf.npy")
    first = next(d for d in demos if "bottle2shelf" in d.source)
    np.testing.assert_allclose(first.p, raw[0, :, :3] / 100.0)
    allp = np.concatenate([d.p for d in demos])
    assert 0.1 < np.abs(allp).max() < 0.8  # metres, not centimetres
    # scalar-first as stored: same rotations as the file's columns 3..6
    np.testing.assert_allclose(np.abs(np.sum(first.Q * raw[0, :, 3:], axis=1)), 1.0, atol=1e-9)
    # the target is the demonstration's own final pose: the state ends at zero
    np.testing.assert_allclose(first.target_p, first.p[-1])
    assert first.sample_rate == pytest.approx(100.0)


def _write_lasa(path, n_demos=3, n=200):
    cells = np.empty((1, n_demos), dtype=object)
    for k in range(n_demos):
        t = np.linspace(0.0, 4.0, n)
        s = 1 - t / 4.0
        pos = np.stack([-40.0 * s * (1 + 0.1 * k), 20.0 * np.sin(np.pi * s) + 5 * s])
        vel = np.gradient(pos, t, axis=1)
        cells[0, k] = {"pos": pos, "t": t[None, :], "vel": vel,
                       "acc": np.gradient(vel, t, axis=1), "dt": t[1] - t[0]}
    scipy.io.savemat(path, {"demos": cells})
    return cells


def test_lasa_mat_written_in_lasa_layout(tmp_path):
    cells = _write_lasa(tmp_path / "Sshape.mat")
    demos = load_demonstrations(tmp_path / "Sshape.mat", "lasa")
    assert len(demos) == 3
    d = demos[1]
    assert d.dim == 2 and d.Q is None and d.n_samples == 200
    np.testing.assert_allclose(d.p, cells[0, 1]["pos"].T / 1000.0)  # mm -> m
    np.testing.assert_allclose(d.target_p, [0.0, 0.0])
    assert "demos{2}" in d.source
    (one,) = load_demonstrations(_one_lasa(tmp_path), "lasa")
    assert one.n_samples == 200


def _one_lasa(tmp_path):
    """A folder with a LASA file of a single demonstration (loadmat gives a bare struct)."""
    (tmp_path / "one").mkdir()
    _write_lasa(tmp_path / "one" / "x.mat", n_demos=1)
    return tmp_path / "one"


def _write_csv(path, header, rows):
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(map(str, r)) for r in rows))
    return path


def _csv_rows(n=30, q=True):
    t = np.linspace(0, 1.5, n)
    p = np.stack([0.3 * t, 0.1 * t, 0.2 * t**2], 1)
    Q = geometry.axis_angle_to_quaternion(np.outer(t, [0.2, 0.0, 0.4]))
    return np.concatenate([t[:, None], p] + ([Q] if q else []), axis=1)


def test_plain_csv_with_receiver_columns(tmp_path):
    rows = _csv_rows()
    rec = np.tile([0.6, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0], (rows.shape[0], 1))
    header = ["t", "x", "y", "z", "qw", "qx", "qy", "qz", "receiver_x", "receiver_y",
              "receiver_z", "receiver_qw", "receiver_qx", "receiver_qy", "receiver_qz"]
    f = _write_csv(tmp_path / "a.csv", header, np.concatenate([rows, rec], 1))
    (d,) = load_demonstrations(f, "csv", target_offset=(0.0, 0.0, 0.05))
    np.testing.assert_allclose(d.p, rows[:, 1:4])
    np.testing.assert_allclose(d.target_p[0], [0.6, 0.0, 1.05])
    np.testing.assert_allclose(np.abs(d.target_Q[0]), RECEIVER_TO_TARGET, atol=1e-12)


def test_plain_csv_position_only_target_is_final_pose(tmp_path):
    f = _write_csv(tmp_path / "b.csv", ["t", "x", "y", "z"], _csv_rows(q=False))
    (d,) = load_demonstrations(tmp_path, "csv")
    assert d.Q is None and d.dim == 3
    np.testing.assert_allclose(d.target_p, d.p[-1])
    assert str(f) == d.source


# ---------------------------------------------------------------------------
# The shipped .csv.gz files and a user's plain .csv copy read the same
# ---------------------------------------------------------------------------


def test_shipped_sets_are_compressed_and_complete(repo_data):
    learning = repo_data / "stl_kth_handovers" / "learning_data"
    assert len(list(learning.glob("*.csv.gz"))) == 888 and not list(learning.glob("*.csv"))
    sample = repo_data / "kth_handover_sample" / "sample_2023"
    assert len(list(sample.glob("*.csv.gz"))) == 30 and not list(sample.glob("*.csv"))
    for folder in ("stl_kth_handovers", "kth_handover_sample", "robottasks",
                   "human_robot_animations"):
        assert "MIT License" in (repo_data / folder / "LICENSE").read_text()
        assert "Cite" in (repo_data / folder / "README.md").read_text()


def test_plain_kth_copy_loads_as_the_compressed_one(tmp_path, kth_folder, plain_copy):
    for f in csv_files(kth_folder):
        plain_copy(f, tmp_path / "sample_2023")
    (plain,) = load_demonstrations(tmp_path / "sample_2023", "kth")
    (packed,) = load_demonstrations(kth_folder, "kth")
    assert plain.source.endswith("giver_RHand_pose_saved.csv")
    assert packed.source.endswith("giver_RHand_pose_saved.csv.gz")
    for key in ("t", "p", "Q", "target_p", "target_Q"):
        assert_same_bits(getattr(plain, key), getattr(packed, key),
                         why="the same text read from the plain and the gzip file")
    assert_same_bits(plain.meta["receiver_Q"], packed.meta["receiver_Q"],
                     why="the same text read from the plain and the gzip file")


def test_plain_stl_copy_loads_as_the_compressed_one(tmp_path, repo_data, plain_copy):
    shipped = repo_data / "stl_kth_handovers"
    for f in csv_files(shipped / "learning_data")[:40]:
        plain_copy(f, tmp_path / "stl_kth_handovers" / "learning_data")
    plain = load_demonstrations(tmp_path / "stl_kth_handovers", "stl")
    packed = load_demonstrations(shipped, "stl")[:40]
    assert len(plain) == 40
    for a, b in zip(plain, packed, strict=True):
        assert a.source.endswith(".csv") and b.source == a.source.replace(
            str(tmp_path), str(repo_data)) + ".gz"
        assert_same_bits(a.t, b.t, why="the same text read from the plain and the gzip file")
        assert_same_bits(a.p, b.p, why="the same text read from the plain and the gzip file")
        assert_same_bits(a.target_p, b.target_p,
                         why="the same text read from the plain and the gzip file")


def test_plain_csv_format_reads_gzip_files_too(tmp_path):
    (tmp_path / "plain").mkdir()
    f = _write_csv(tmp_path / "plain" / "d.csv", ["t", "x", "y", "z", "qw", "qx", "qy", "qz"],
                   _csv_rows())
    (plain,) = load_demonstrations(tmp_path / "plain", "csv")
    (tmp_path / "packed").mkdir()
    with open(f, "rb") as src, gzip.open(tmp_path / "packed" / "d.csv.gz", "wb") as dst:
        shutil.copyfileobj(src, dst)
    (packed,) = load_demonstrations(tmp_path / "packed", "csv")
    assert_same_bits(plain.p, packed.p, why="the same text read from the plain and the gzip file")
    assert_same_bits(plain.Q, packed.Q, why="the same text read from the plain and the gzip file")
    write_csv(packed, tmp_path / "again.csv")  # and round trips through the writer
    (again,) = load_demonstrations(tmp_path / "again.csv", "csv")
    np.testing.assert_allclose(again.p, plain.p, atol=1e-9)


def test_one_name_plain_and_compressed_is_an_error(tmp_path, kth_folder, plain_copy):
    folder = _kth_copy(tmp_path, kth_folder, plain_copy)
    shutil.copy(kth_folder / "giver_RHand_pose_saved.csv.gz", folder)
    with pytest.raises(DataError, match=r"giver_RHand_pose_saved\.csv and "
                                        r"giver_RHand_pose_saved\.csv\.gz are the same recording"):
        load_demonstrations(folder, "kth")


def test_damaged_gzip_file_is_a_data_error(tmp_path, kth_folder):
    folder = tmp_path / "stl"
    folder.mkdir()
    (folder / "junk.csv.gz").write_bytes(b"this is not gzip data")
    with pytest.raises(DataError, match=r"junk\.csv\.gz: not a readable gzip-compressed CSV"):
        load_demonstrations(folder, "stl")
    data = (kth_folder / "giver_RHand_pose_saved.csv.gz").read_bytes()
    (folder / "junk.csv.gz").write_bytes(data[: len(data) // 2])  # truncated download
    with pytest.raises(DataError, match=r"junk\.csv\.gz: not a readable gzip-compressed CSV"):
        load_demonstrations(folder, "stl")


# ---------------------------------------------------------------------------
# Bad files: one clear DataError naming the file and the problem
# ---------------------------------------------------------------------------

POSE_HEADER = "x,y,z,q0,q1,q2,q3\n"


def _kth_copy(tmp_path, kth_folder, plain_copy):
    """The two hands of the sample as the source's plain CSV files, to damage."""
    dst = tmp_path / "handover_1"
    for name in ("giver_RHand_pose_saved.csv.gz", "taker_RHand_pose_saved.csv.gz"):
        plain_copy(kth_folder / name, dst)
    return dst


def _edit_line(path, line_no, new):
    lines = path.read_text().splitlines()
    lines[line_no] = new
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(
    "damage, message",
    [
        ("empty", r"giver_RHand_pose_saved\.csv: the file is empty"),
        ("truncated", r"giver_RHand_pose_saved\.csv: line 11 has 4 fields .*truncated"),
        ("columns", r"giver_RHand_pose_saved\.csv: wrong columns: missing q3"),
        ("text", r"giver_RHand_pose_saved\.csv: line 6, column 'y': 'abc' is not a number"),
        ("nan", r"giver_RHand_pose_saved\.csv: sample 20: position is NaN"),
        ("quaternion", r"giver_RHand_pose_saved\.csv: sample 30: quaternion is not unit"),
        ("taker_nan", r"taker_RHand_pose_saved\.csv: sample 12: pose is NaN"),
    ],
)
def test_bad_kth_files(tmp_path, kth_folder, plain_copy, damage, message):
    folder = _kth_copy(tmp_path, kth_folder, plain_copy)
    giver = folder / "giver_RHand_pose_saved.csv"
    if damage == "empty":
        giver.write_text("")
    elif damage == "truncated":
        text = giver.read_text().splitlines()[:11]
        giver.write_text("\n".join([*text[:-1], ",".join(text[-1].split(",")[:4])]))
    elif damage == "columns":
        _edit_line(giver, 0, "x,y,z,q0,q1,q2,w")
    elif damage == "text":
        _edit_line(giver, 5, "-0.45,abc,0.85,0.27,-0.57,0.74,0.21")
    elif damage == "nan":
        _edit_line(giver, 21, "nan,nan,nan,nan,nan,nan,nan")
    elif damage == "quaternion":
        _edit_line(giver, 31, "-0.45,-0.51,0.85,0.5,0.5,0.5,0.9")
    elif damage == "taker_nan":
        _edit_line(folder / "taker_RHand_pose_saved.csv", 13, "nan,nan,nan,nan,nan,nan,nan")
    with pytest.raises(DataError, match=message) as info:
        load_demonstrations(folder, "kth")
    assert "\n" not in str(info.value)


def test_folder_without_expected_files(tmp_path, kth_folder, plain_copy):
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(DataError, match=r"empty_dir: no handover recordings found.*giver_RHand"):
        load_demonstrations(tmp_path / "empty_dir", "kth")
    folder = _kth_copy(tmp_path, kth_folder, plain_copy)
    (folder / "taker_RHand_pose_saved.csv").unlink()
    with pytest.raises(DataError, match=r"handover_1: found giver_RHand.* no taker_RHand"):
        load_demonstrations(folder, "kth")
    with pytest.raises(DataError, match=r"no RoboTasks \.npy files"):
        load_demonstrations(tmp_path / "empty_dir", "robottasks")
    with pytest.raises(DataError, match=r"no LASA \.mat files"):
        load_demonstrations(tmp_path / "empty_dir", "lasa")
    with pytest.raises(DataError, match="no such file or folder"):
        load_demonstrations(tmp_path / "missing", "stl")


def test_duplicated_time_stamps_in_csv_and_stl(tmp_path, repo_data, plain_copy):
    rows = _csv_rows()
    rows[8, 0] = rows[7, 0]
    f = _write_csv(tmp_path / "dup.csv", ["t", "x", "y", "z", "qw", "qx", "qy", "qz"], rows)
    with pytest.raises(DataError, match=r"dup\.csv: sample 8: duplicated time stamp"):
        load_demonstrations(f, "csv")
    src = plain_copy(csv_files(repo_data / "stl_kth_handovers" / "learning_data")[0],
                         tmp_path / "plain")
    lines = src.read_text().splitlines()
    lines[4] = lines[3]
    (tmp_path / "stl").mkdir()
    (tmp_path / "stl" / src.name).write_text("\n".join(lines))
    with pytest.raises(DataError, match=rf"{src.name}: sample 3: duplicated time stamp"):
        load_demonstrations(tmp_path / "stl", "stl")


def test_bad_csv_columns_and_values(tmp_path):
    rows = _csv_rows()
    with pytest.raises(DataError, match=r"c1\.csv: wrong columns: missing z"):
        load_demonstrations(_write_csv(tmp_path / "c1.csv", ["t", "x", "y", "q"], rows[:, :4]),
                            "csv")
    with pytest.raises(DataError, match=r"c2\.csv: wrong columns: unknown q_w"):
        load_demonstrations(
            _write_csv(tmp_path / "c2.csv", ["t", "x", "y", "z", "q_w"], rows[:, :5]), "csv")
    with pytest.raises(DataError, match=r"c3\.csv: wrong columns: orientation columns "
                                        "incomplete, missing qz"):
        load_demonstrations(
            _write_csv(tmp_path / "c3.csv", ["t", "x", "y", "z", "qw", "qx", "qy"], rows[:, :7]),
            "csv")
    bad = rows.copy()
    bad[12, 4:] = [0.9, 0.9, 0.0, 0.0]
    with pytest.raises(DataError, match=r"c4\.csv: sample 12: quaternion is not unit length"):
        load_demonstrations(_write_csv(tmp_path / "c4.csv", ["t", "x", "y", "z", "qw", "qx",
                                                             "qy", "qz"], bad), "csv")
    (tmp_path / "c5.csv").write_text("t,x,y,z\n")
    with pytest.raises(DataError, match=r"c5\.csv: the file has a header but no data rows"):
        load_demonstrations(tmp_path / "c5.csv", "csv")


def test_bad_npy_and_mat(tmp_path):
    np.save(tmp_path / "flat.npy", np.zeros((10, 7)))
    with pytest.raises(DataError, match=r"flat\.npy: expected a numeric array of shape"):
        load_demonstrations(tmp_path / "flat.npy", "robottasks")
    nan = np.zeros((1, 50, 7))
    nan[..., 3] = 1.0
    nan[..., 0] = np.linspace(0, 10, 50)
    nan[0, 17, :] = np.nan
    np.save(tmp_path / "nan.npy", nan)
    with pytest.raises(DataError, match=r"nan\.npy \[demonstration 0\]: sample 17: position"):
        load_demonstrations(tmp_path / "nan.npy", "robottasks")
    (tmp_path / "junk.mat").write_bytes(b"not a mat file at all")
    with pytest.raises(DataError, match=r"junk\.mat: not a readable MATLAB file"):
        load_demonstrations(tmp_path / "junk.mat", "lasa")
    scipy.io.savemat(tmp_path / "novar.mat", {"x": np.zeros(3)})
    with pytest.raises(DataError, match=r"novar\.mat: no variable 'demos'"):
        load_demonstrations(tmp_path / "novar.mat", "lasa")


def test_unknown_format_and_option(tmp_path):
    with pytest.raises(DataError, match="unknown data format 'bvh'"):
        load_demonstrations(tmp_path, "bvh")
    with pytest.raises(DataError, match="option not understood by the 'lasa' loader"):
        load_demonstrations(tmp_path, "lasa", rate=10.0)
