"""The ``vicon`` format on the shipped Vicon clips (data/human_robot_animations), and on
broken copies of them: header, units, rotations, tracking faults, the reach, the hand frame."""

from __future__ import annotations

import csv
import gzip
import json
import shutil

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tolerances import assert_same_bits, assert_within_ulp

from handover_drake import geometry
from handover_drake.data import load_demonstrations, load_training_set
from handover_drake.data.vicon import (
    MAX_TURN_PER_FRAME,
    STILL_SPEED,
    clean_track,
    hand_speed,
    info_path,
    read_clip_info,
    read_vicon_csv,
)
from handover_drake.errors import DataError

#: The clips presented upright (thumb on top); the others present palm down.
UPRIGHT = {f"HumanRobotHandover/{k}" for k in range(8)} | {"RobotHumanHandover/8"}


@pytest.fixture(scope="module")
def vicon_root(repo_data):
    return repo_data / "human_robot_animations"


@pytest.fixture(scope="module")
def reaches(vicon_root):
    return {d.meta["clip"]: d for d in load_demonstrations(vicon_root, "vicon")}


def _raw_rows(path):
    """The file's rows through the standard library alone (an independent reading)."""
    with gzip.open(path, "rt", encoding="utf-8-sig", newline="") as f:
        return list(csv.reader(f))


# ---------------------------------------------------------------------------
# The shipped clips
# ---------------------------------------------------------------------------


def test_every_distinct_clip_gives_one_reach(reaches, vicon_root):
    # 11 presenting, 7 taking; RobotHumanHandover/0..7 are HumanRobotHandover's recordings
    # (their info files have no CSV beside them) and are not read twice.
    assert len(reaches) == 18
    assert sum(c.startswith("HumanRobotHandover/") for c in reaches) == 11
    assert not any(f"RobotHumanHandover/{k}" in reaches for k in range(8))
    for clip, d in reaches.items():
        folder, name = clip.split("/")
        info = json.loads((vicon_root / folder / f"{name}_info.json").read_text())
        assert d.meta["hand"] == info["object_holding_hand"]
        assert d.meta["keyframes"] == tuple(info["keyframes"])
        assert d.sample_rate == pytest.approx(100.0)
        assert d.dim == 6 and not d.moving_target
        # the target is the reach's own final pose, copied
        assert_same_bits(d.target_p, d.p[-1], why="the target is the reach's last sample")
        assert_same_bits(d.target_Q, d.Q[-1], why="the target is the reach's last sample")


def _raw_segment(rows, segment, start, end):
    """``(N, 6)`` RX..TZ of ``segment`` in data rows ``start..end`` of a raw export."""
    col = [c.strip() for c in rows[2]].index(f"Global Angle {segment}:{segment}")
    return np.array([[float(x) for x in r[col: col + 6]] for r in rows[5 + start: 6 + end]])


def test_metres_and_quaternions_match_the_raw_file(vicon_root):
    f = vicon_root / "HumanRobotHandover" / "1.csv.gz"
    (d,) = load_demonstrations(f, "vicon", frame="world")
    start, end = d.meta["rows"]
    raw = _raw_segment(_raw_rows(f), "right_hand", start, end)
    # mm → m is one correctly rounded division of the same parsed number: within 1 ULP
    assert_within_ulp(d.p, raw[:, 3:] / 1000.0, ulps=1)
    # rotation vector → rotation, then the hand frame: +90° about the segment's y axis
    R_expected = (Rotation.from_rotvec(raw[:, :3]) * Rotation.from_euler("y", 90, degrees=True))
    R_loaded = geometry.quaternion_to_rotation_matrix(d.Q)
    # two independent rotation routines: they agree to a few ULP of the unit entries
    np.testing.assert_allclose(R_loaded, R_expected.as_matrix(), rtol=0, atol=1e-12)
    assert np.all(np.sum(d.Q[1:] * d.Q[:-1], axis=1) > 0)  # sign-continuous


def test_body_frame_removes_the_pelvis_travel(reaches, vicon_root):
    f = vicon_root / "HumanRobotHandover" / "1.csv.gz"
    d = reaches["HumanRobotHandover/1"]
    assert d.meta["frame"] == "body"
    start, end = d.meta["rows"]
    rows = _raw_rows(f)
    hand = _raw_segment(rows, "right_hand", start, end)[:, 3:] / 1000.0
    hip = _raw_segment(rows, "hip", start, end)[:, 3:] / 1000.0
    expected = hand - hip + hip[-1]  # relative to the pelvis, ending where the hand ends
    # a few additions of metre-sized values: within 1e-14 m
    np.testing.assert_allclose(d.p, expected, rtol=0, atol=1e-14)
    # (b - b) + p is p exactly: the reach's end is the recorded hand's
    assert_within_ulp(d.target_p, hand[-1], ulps=1)
    # the walk is gone: every walking clip's reach in the world starts more than a metre
    # from its end; relative to the pelvis the arm's reach is under 0.8 m
    for k in range(8):
        world = load_demonstrations(vicon_root / "HumanRobotHandover" / f"{k}.csv.gz",
                                    "vicon", frame="world")[0]
        body = reaches[f"HumanRobotHandover/{k}"]
        assert np.linalg.norm(world.p[0] - world.p[-1]) > 1.0
        assert np.linalg.norm(body.p[0] - body.p[-1]) < 0.8
        assert_same_bits(body.p[-1], world.p[-1], why="(b - b) + p is p: both end at the "
                         "recorded hand")
        assert_same_bits(body.Q[-1], world.Q[-1], why="orientations are the recorded ones in "
                         "either frame")


def test_header_rate_segments_and_first_frame(vicon_root):
    clip = read_vicon_csv(vicon_root / "HumanRobotHandover" / "advanced_2.csv.gz")
    assert clip.rate_hz == 100.0
    assert clip.first_frame == 42  # this export starts at frame 42; rows count from 0
    assert sorted(clip.position) == sorted(
        ["collar", "head", "left_elbow", "left_hand", "left_shoulder", "right_elbow",
         "right_hand", "right_shoulder", "hip"])
    # the trailing blank line is not a frame
    assert clip.n_rows == len([r for r in _raw_rows(clip.path)[5:] if any(r)])


def test_each_reach_ends_at_rest_where_the_person_presents(reaches, vicon_root):
    for clip, d in reaches.items():
        k0, k1 = d.meta["keyframes"]
        start, end = d.meta["rows"]
        assert start < k0 and k0 - 50 <= end <= k1, clip  # checked against the keyframes
        assert hand_speed(d.p, 100.0).max() > 0.3, clip  # a reach, not an adjustment
        folder, name = clip.split("/")
        raw = read_vicon_csv(vicon_root / folder / f"{name}.csv.gz")
        track = raw.position[f"{d.meta['hand']}_hand"]
        # at rest for the 0.1 s after the reach, on the clip's own track
        assert np.all(hand_speed(track, 100.0)[end: end + 10] < STILL_SPEED), clip
        # the reach ends near where the hand is held through the present phase: the
        # median hand position over the keyframes (15 cm: the hold drifts by up to that)
        held = np.nanmedian(track[k0: k1 + 1], axis=0)
        assert np.linalg.norm(d.p[-1] - held) < 0.15, clip


def test_hand_frame_z_along_the_hand_y_up_when_upright(reaches, vicon_root):
    """H's z runs along the hand (from the elbow toward the fingers) for either hand, and
    its y points up in the clips presented upright: the mapping of the segment frame,
    mirrored for the left hand, is right."""
    for clip, d in reaches.items():
        folder, name = clip.split("/")
        raw = read_vicon_csv(vicon_root / folder / f"{name}.csv.gz")
        end = d.meta["rows"][1]
        forearm = d.p[-1] - raw.position[f"{d.meta['hand']}_elbow"][end]
        forearm /= np.linalg.norm(forearm)
        R = geometry.quaternion_to_rotation_matrix(d.Q[-1])
        # 30°: the wrist is bent a little when presenting; a wrong axis is ≥ 60° off
        assert R[:, 2] @ forearm > np.cos(np.radians(30)), clip
        if clip in UPRIGHT:
            assert R[2, 1] > np.cos(np.radians(60)), clip  # y up (the capture frame's z)
        else:
            assert R[2, 1] < np.cos(np.radians(55)), clip  # presented palm down or turned


def test_the_flipped_frames_inside_a_reach_are_repaired(reaches, vicon_root):
    # HumanRobotHandover/2: Vicon flips the right hand by 180° in rows 294-305, mid-reach.
    d = reaches["HumanRobotHandover/2"]
    assert set(range(294, 306)) <= set(d.meta["filled_rows"])
    raw = read_vicon_csv(vicon_root / "HumanRobotHandover" / "2.csv.gz")
    flip = Rotation.from_rotvec(raw.rotvec["right_hand"][[293, 294]])
    assert (flip[1] * flip[0].inv()).magnitude() > np.radians(170)
    # no step of the repaired reach turns the hand by more than the jump threshold
    step = geometry.quaternion_product(geometry.quaternion_inverse(d.Q[:-1]), d.Q[1:])
    assert np.max(2 * np.arccos(np.clip(np.abs(step[:, 0]), 0, 1))) < MAX_TURN_PER_FRAME


def test_training_set_splits_the_reaches_by_side(vicon_root):
    ts = load_training_set(vicon_root, "vicon", seed=0)
    assert ts.info["format"] == "vicon" and ts.info["split"] == "half-space"
    assert ts.info["n_demos"] == 18 and ts.dim == 6
    assert ts.info["n_demos_train"] + ts.info["n_demos_test"] == 18


# ---------------------------------------------------------------------------
# Tracking repair on a track built to have each fault
# ---------------------------------------------------------------------------


def test_tracking_repair_fills_glitches_and_short_gaps_only():
    n, rate = 200, 100.0
    t = np.arange(n) / rate
    p = np.stack([0.3 * t, 0.1 * t, np.zeros(n)], axis=1)  # 0.3 m/s, straight
    rotvec = np.stack([np.zeros(n), np.zeros(n), 0.5 * t], axis=1)  # turning about z
    p[50] += [0.06, 0, 0]
    rotvec[50] = [np.pi, 0, 0]  # one flipped frame (the shipped set's one-frame glitch)
    p[80:83] = np.nan  # a 3-frame gap
    p[120:150] = np.nan  # a 0.3 s gap: longer than is filled
    out_p, Q, filled, jumps = clean_track(rotvec, p, rate)
    assert filled[50] and filled[80:83].all() and not filled[120:150].any()
    truth = np.stack([0.3 * t, 0.1 * t, np.zeros(n)], axis=1)
    # linear interpolation of a straight constant-speed track is exact to rounding
    np.testing.assert_allclose(out_p[[50, 80, 81, 82]], truth[[50, 80, 81, 82]], atol=1e-12)
    expected = Rotation.from_rotvec(np.stack([np.zeros(n), np.zeros(n), 0.5 * t], 1)[50])
    # slerp of a constant-rate turn about one axis is exact to rounding
    assert (Rotation.from_quat(Q[50], scalar_first=True) * expected.inv()).magnitude() < 1e-9
    assert np.isnan(out_p[120:150]).all() and jumps.size == 0


def test_a_long_flip_is_left_as_a_jump():
    n = 200
    p = np.zeros((n, 3))
    rotvec = np.zeros((n, 3))
    rotvec[60:100] = [np.pi, 0, 0]  # 0.4 s upside down: not a glitch, a jump in and out
    *_, jumps = clean_track(rotvec, p, 100.0)
    assert jumps.tolist() == [60, 100]


# ---------------------------------------------------------------------------
# Bad input: one line naming the file and what is wrong
# ---------------------------------------------------------------------------


@pytest.fixture
def clip_copy(vicon_root, tmp_path):
    """A plain copy of HumanRobotHandover/1 and its info file; returns (csv, info)."""
    src = vicon_root / "HumanRobotHandover" / "1.csv.gz"
    dst = tmp_path / "1.csv"
    with gzip.open(src, "rb") as f_in, open(dst, "wb") as f_out:
        shutil.copyfileobj(f_in, f_out)
    info = tmp_path / "1_info.json"
    shutil.copy(vicon_root / "HumanRobotHandover" / "1_info.json", info)
    return dst, info


def _edit_line(path, line: int, edit):
    lines = path.read_text(encoding="utf-8-sig").split("\n")
    lines[line - 1] = edit(lines[line - 1])
    path.write_text("\n".join(lines), encoding="utf-8")


def _fails(path, *fragments):
    with pytest.raises(DataError) as e:
        load_demonstrations(path, "vicon")
    msg = str(e.value)
    assert "\n" not in msg
    for fragment in fragments:
        assert fragment in msg, msg
    return msg


def test_the_plain_copy_reads_like_the_shipped_file(clip_copy, reaches):
    (d,) = load_demonstrations(clip_copy[0], "vicon")
    shipped = reaches["HumanRobotHandover/1"]
    for a, b in ((d.p, shipped.p), (d.Q, shipped.Q)):
        assert_same_bits(a, b, why="the same bytes, read plain and through gzip")


def test_missing_info_file(clip_copy):
    clip_copy[1].unlink()
    _fails(clip_copy[0], "1_info.json not found", "needs its info file beside it")


def test_info_file_bad_hand_bad_keyframes_bad_json(clip_copy):
    csv_path, info = clip_copy
    base = json.loads(info.read_text())
    info.write_text(json.dumps({**base, "object_holding_hand": "both"}))
    _fails(csv_path, "1_info.json", "object_holding_hand must be 'left' or 'right'")
    info.write_text(json.dumps({**base, "keyframes": [790, 380]}))
    _fails(csv_path, "keyframes must be two increasing row indices", "[790, 380]")
    info.write_text(json.dumps({**base, "keyframes": [380, 5000]}))
    _fails(csv_path, "within the clip's 1121 frames")
    info.write_text('{"keyframes": [380, 790], ')
    _fails(csv_path, "1_info.json: not valid JSON")


@pytest.mark.parametrize("line, edit, fragments", [
    (1, lambda s: "Trajectories", ("line 1 is 'Trajectories', expected 'Objects'",)),
    (2, lambda s: "fast", ("line 2 must hold the frame rate in Hz",)),
    (3, lambda s: s.replace("Global Angle right_hand", "Angle right_hand"),
     ("line 3, column", "expected a segment named 'Global Angle SUBJECT:SEGMENT'")),
    (4, lambda s: s.replace("Frame,Sub Frame", "Time,Sub Frame"),
     ("line 4 must start with 'Frame,Sub Frame'",)),
    (4, lambda s: s.replace("RX,RY,RZ", "RZ,RY,RX", 1),
     ("segment 'Global Angle collar:collar' must have the columns RX,RY,RZ,TX,TY,TZ",)),
    (5, lambda s: s.replace("mm", "m", 1),
     ("line 5:", "must be in rad,rad,rad,mm,mm,mm")),
    (100, lambda s: s.rsplit(",", 3)[0], ("line 100 has 53 fields but the header has 56",)),
    (100, lambda s: ",".join([*s.split(",")[:3], "abc", *s.split(",")[4:]]),
     ("line 100, column 4: 'abc' is not a number",)),
    (100, lambda s: "", ("line 101: frame 96 after 94", "numbered consecutively")),
])
def test_malformed_export(clip_copy, line, edit, fragments):
    _edit_line(clip_copy[0], line, edit)
    _fails(clip_copy[0], "1.csv", *fragments)


def test_holding_hand_not_in_the_export(clip_copy):
    _edit_line(clip_copy[0], 3,
               lambda s: s.replace("right_hand:right_hand", "right_palm:right_palm"))
    _fails(clip_copy[0], "no segment 'right_hand'", "object_holding_hand of 1_info.json")


def test_long_untracked_gap_inside_the_reach(clip_copy):
    rows = clip_copy[0].read_text(encoding="utf-8-sig").split("\n")
    header = [c.strip() for c in rows[2].split(",")]
    col = header.index("Global Angle right_hand:right_hand")
    for i in range(5 + 200, 5 + 240):  # 0.4 s of the reach (rows 29-406) untracked
        fields = rows[i].split(",")
        fields[col: col + 6] = [""] * 6
        rows[i] = ",".join(fields)
    clip_copy[0].write_text("\n".join(rows), encoding="utf-8")
    _fails(clip_copy[0], "right_hand is not tracked in rows", "gaps longer than 0.15 s")


def test_hand_that_never_reaches(clip_copy):
    rows = clip_copy[0].read_text(encoding="utf-8-sig").split("\n")
    still = rows[5].split(",")
    for i in range(5, len(rows)):  # every frame the first one: the person never moves
        if rows[i].strip():
            rows[i] = ",".join([rows[i].split(",")[0], *still[1:]])
    clip_copy[0].write_text("\n".join(rows), encoding="utf-8")
    _fails(clip_copy[0], "never moves faster than 0.4 m/s", "no reach to learn from")


def test_truncated_gzip_and_wrong_kinds_of_path(vicon_root, tmp_path):
    src = (vicon_root / "HumanRobotHandover" / "1.csv.gz").read_bytes()
    (tmp_path / "1.csv.gz").write_bytes(src[: len(src) // 2])
    shutil.copy(vicon_root / "HumanRobotHandover" / "1_info.json", tmp_path)
    _fails(tmp_path / "1.csv.gz", "not a readable gzip-compressed CSV file")
    _fails(tmp_path / "1_info.json", "the vicon format reads a clip NAME.csv or NAME.csv.gz")
    (tmp_path / "empty").mkdir()
    _fails(tmp_path / "empty", "no Vicon clips found")


def test_info_reader_names_the_problem(tmp_path):
    f = tmp_path / "x_info.json"
    f.write_text("[1, 2]")
    with pytest.raises(DataError, match="expected a JSON object"):
        read_clip_info(f, 100)
    assert info_path(tmp_path / "a.csv.gz") == tmp_path / "a_info.json"


def test_unknown_frame(vicon_root):
    with pytest.raises(DataError, match="frame must be one of body, world; got 'hip'"):
        load_demonstrations(vicon_root / "HumanRobotHandover" / "1.csv.gz", "vicon", frame="hip")
