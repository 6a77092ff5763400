"""End to end: the real diagram with real contact physics, as a user runs it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from handover_drake.cli import main
from handover_drake.scenario.builder import all_systems, build_handover, diagram_svg
from handover_drake.scenario.config import load_scenario
from handover_drake.scenario.frames import hand_target_offset
from handover_drake.scenario.simulate import simulate
from handover_drake.systems.poses import pose_from_vector

#: The object is gripped 5 cm from its centre: its centre stays this close to a grasp frame
#: while a hand holds it, m.
HELD_DISTANCE = 0.09

#: The other shipped presets (each about 5-10 s of wall time, so they run by default).
OTHER_PRESETS = ["mixed", "fixed", "light_cuboid", "heavy_cylinder", "pose_changes",
                 "replay_human"]


@pytest.fixture(scope="module")
def moving():
    return simulate("moving")


#: The bound on the giver's overshoot below zero before release, a fraction of the weight
#: (issue 12 item 2), for every preset.
MAX_OVERSHOOT = 0.3

#: Every joint of both arms stays this far from its limit over a whole moving run, deg (the
#: receiver starts 6.8° from its a4 limit; its compliant arm overshoots a stopping reference
#: by up to about 2°). Before the retreat kept its joint-limit margin the receiver's a4 came
#: to 0.26° from its limit and the giver's to 1.01°.
LIMIT_CLEARANCE_DEG = 4.0


def _check_success(result):
    o, ev = result.outcome, result.events
    assert o["success"], result.summary()
    assert not o["dropped"]
    assert o["object_in_receiver_grip"]
    # Section 5: the giver lets go only after the joint grasp and the load's zero crossing.
    assert ev["joint_grasp"] < ev["release"]
    assert ev["zero_crossing"] <= ev["release"]
    assert ev["retract"] > ev["release"]
    # The object ends up carried by the receiver's wrist, clear of the giver's open hand.
    tail = result.logs["t"] > result.logs["t"][-1] - 0.2
    weight = {"cylinder_300g": 0.3, "cuboid_100g": 0.1, "cylinder_1kg": 1.0}[
        result.scenario.object] * 9.81
    assert np.median(result.logs["receiver_load"][tail]) == pytest.approx(weight, rel=0.25)
    assert np.all(result.logs["giver_fingers"][-1] > 0.08)  # open
    logs = result.logs
    assert np.linalg.norm(logs["object_pose"][-1, :3] - logs["giver_pose"][-1, :3]) > 0.1
    # Judged from contacts: released while both receiver fingers pressed and its wrist
    # carried the load; the load passed over 100-400 ms with a small overshoot (issue 12).
    assert o["released_after_joint_grasp"] and o["released_after_load_transfer"]
    assert o["failure_reason"] is None and not o["touched_floor"]
    assert 0.1 <= o["transfer_time_s"] <= 0.4, o
    assert o["giver_overshoot_fraction"] <= MAX_OVERSHOOT, o
    # No arm came near a singularity or onto a joint limit (scenario/dexterity.py).
    assert not o["warnings"], o["dexterity"]
    # While loosened the giver's fingers barely pressed (the light hold follows the giver's
    # load, at or below zero while the receiver carries the object and pulls), and the load
    # went no further below zero than before the loosening: the receiver pulled the object
    # out of them without a fight. The open fingers slid off the object as the giver
    # withdrew: once they have opened (0.1 s after the light hold) neither they nor the
    # palm touch it again (contact results).
    rc = result.scenario.release
    t_open = result.events["release"] + rc.loosen_time
    light = (logs["t"] > result.events["release"] + 0.03) & (logs["t"] < t_open)
    firm = logs["t"] < result.events["joint_grasp"]
    pressed = np.median(logs["contact_forces"][light, :2])
    assert pressed < 0.1 * np.median(logs["contact_forces"][firm, :2])
    assert o["giver_overshoot_while_loosened_N"] <= o["giver_overshoot_N"] + 0.05 * weight, o
    after = logs["t"] > t_open + 0.1
    assert np.all(logs["contact_forces"][after, :3] == 0.0)
    # Both arms retract to their start configurations (the receiver with the object).
    s = result.scenario
    # (2.5 s after the retreat began; the giver of pose_changes is still 5° away then)
    assert np.degrees(np.abs(logs["giver_joints"][-1, :7] - np.radians(s.giver.q0_deg))).max() < 6.0
    if s.receiver.behaviour in ("arm_ds", "fixed_site"):
        q0 = np.radians(s.receiver.q0_deg)
        # Its reference is back at the start; the compliant arm sags under the object it
        # carries (1 kg: about 9° at one joint).
        assert np.degrees(np.abs(logs["receiver_reference"][-1, :7] - q0)).max() < 2.0
        assert np.degrees(np.abs(logs["receiver_joints"][-1, :7] - q0)).max() < 12.0


def test_moving_target_handover_succeeds(moving):
    _check_success(moving)


def test_both_arms_stay_clear_of_their_joint_limits_through_the_retreat(moving):
    """Measured from the logged joints of both arms, the whole run: the closest any joint
    comes to its limit (the receiver's compliant arm included, whose real joints lag and
    overshoot its IK's reference)."""
    from handover_drake.scenario.frames import pose_from_config
    from handover_drake.scenario.station import add_control_arm

    s = moving.scenario
    for who, arm in (("giver", s.giver), ("receiver", s.receiver)):
        plant, _ = add_control_arm(pose_from_config(arm.base_xyz, arm.base_rpy_deg))
        q = moving.logs[f"{who}_joints"][:, :7]
        margin = np.minimum(q - plant.GetPositionLowerLimits(),
                            plant.GetPositionUpperLimits() - q)
        assert np.degrees(margin.min()) > LIMIT_CLEARANCE_DEG, (who, np.degrees(margin.min()))
        # Retracted: the arm moved at all after the release (the check is not vacuous).
        after = moving.logs["t"] > moving.events["retract"]
        assert np.ptp(q[after], axis=0).max() > np.radians(5.0), who


def test_moving_target_exchange_site_was_told_to_neither_arm(moving):
    """Case 1: each arm targets the other's current hand; where they meet emerges."""
    logs, s = moving.logs, moving.scenario
    # The logged hand poses are the paper's hand frames H, as the DS sees them.
    giver_offset = hand_target_offset(s.grasp_separation, giver=True)
    receiver_offset = hand_target_offset(s.grasp_separation, giver=False)
    giver_first_target = (pose_from_vector(logs["receiver_pose"][0]) @ giver_offset).translation()
    receiver_first_target = (
        pose_from_vector(logs["giver_pose"][0]) @ receiver_offset
    ).translation()
    exchange = moving.exchange_pose[:3]
    assert np.linalg.norm(exchange - giver_first_target) > 0.1
    assert np.linalg.norm(moving.receiver_exchange_pose[:3] - receiver_first_target) > 0.1
    # Both hands moved toward each other (neither stood still as a fixed target).
    for key in ("giver_pose", "receiver_pose"):
        i = np.searchsorted(logs["t"], moving.events["joint_grasp"])
        assert np.linalg.norm(logs[key][i, :3] - logs[key][0, :3]) > 0.10


def test_cases_2_and_3_go_to_where_case_1_met(moving):
    """Section 6: case 2's fixed target "was set at the exchange location resulting from the
    first simulation case"; the mixed and fixed presets hold the simulated one."""
    from pydrake.math import RotationMatrix

    from handover_drake.scenario.frames import pose_from_config

    met = pose_from_vector(moving.exchange_pose)
    for name in ("mixed", "fixed"):
        site = load_scenario(name).exchange_site
        X = pose_from_config(site.xyz, site.rpy_deg)
        assert np.linalg.norm(X.translation() - met.translation()) < 0.002, name
        R = RotationMatrix(X.rotation().matrix().T @ met.rotation().matrix())
        assert np.degrees(R.ToAngleAxis().angle()) < 0.5, name


def test_load_crosses_zero_only_after_the_joint_grasp(moving):
    logs, ev = moving.logs, moving.events
    t, load = logs["t"], logs["giver_load"]
    before = (t > 0.05) & (t < ev["joint_grasp"] - 0.05)
    # Holding the bottle during the approach: the load is its weight, give or take the
    # arm's accelerations, so it may dip but the detector is not armed yet.
    weight = 0.3 * 9.81
    assert np.mean(load[before] > 0.0) > 0.9
    assert np.median(load[before]) == pytest.approx(weight, rel=0.15)
    assert not (ev["release"] < ev["joint_grasp"])
    i_rel = np.searchsorted(t, ev["release"])
    assert load[i_rel] < 0.0  # released with the receiver pulling


def test_motion_starts_smoothly_from_rest(moving):
    """Section 7: the filtered twist ramps up from zero although the DS output is not zero."""
    cmd = moving.logs["giver_twist_command"]
    speed = np.linalg.norm(cmd[:, :3], axis=1)
    assert speed[0] < 0.05
    assert np.max(speed[:30]) > 0.1


def test_receiver_that_never_pulls_keeps_the_object_in_the_givers_hand(tmp_path):
    result = simulate("unreliable_receiver")
    o, ev = result.outcome, result.events
    assert math.isfinite(ev["joint_grasp"])  # the receiver did close on the object
    assert not o["released"] and not math.isfinite(ev["release"])
    assert not o["dropped"]
    assert o["object_in_giver_grip"]
    assert not o["success"] and o["failure_reason"] == "receiver_never_pulled"
    assert o["object_in_giver_hand"] and o["object_in_receiver_fingers"]
    assert math.isfinite(ev["timeout"])
    # The giver stays while it still sees the receiver's hand on the object (it says so:
    # the failure reason), rather than tear the object out of the receiver's hand.
    i = np.searchsorted(result.logs["t"], ev["timeout"])
    moved = np.linalg.norm(result.logs["giver_pose"][i:, :3] - result.logs["giver_pose"][i, :3],
                           axis=1)
    assert moved.max() < 0.02
    d = np.linalg.norm(result.logs["object_pose"][:, :3] - result.logs["giver_pose"][:, :3], axis=1)
    assert d.max() < HELD_DISTANCE
    # The giver's fingers are still closed on the bottle (radius 4.4 cm), which may sit
    # a few mm off-centre after the receiver's grip.
    fingers = result.logs["giver_fingers"][-1]
    assert fingers.sum() == pytest.approx(0.088, abs=0.004) and fingers.min() > 0.035
    # The figures are drawn for a handover without a release too.
    from handover_drake.scenario.plots import write_plots

    files = write_plots(result, tmp_path)
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in files.values() if p.suffix == ".png")
    assert all(b"<svg" in p.read_bytes() for p in files.values() if p.suffix == ".svg")
    assert len(files) == 6


@pytest.mark.parametrize("name", OTHER_PRESETS)
def test_every_other_preset_succeeds(name):
    _check_success(simulate(name))


def test_diagram_svg_renders_with_every_system_named():
    s = load_scenario("moving")
    svg = diagram_svg(s, max_depth=2)
    assert svg.lstrip().startswith("<?xml") and "</svg>" in svg
    names = [sys_.get_name() for sys_ in all_systems(build_handover(s).diagram)]
    for expected in ("plant", "giver_ds", "giver_velocity_filter", "giver_diff_ik",
                     "giver_wrist_load", "release_logic", "receiver_grasp_logic",
                     "receiver_diff_ik"):
        assert expected in names
        assert expected in svg
    assert all(n and not n.startswith("drake/") for n in names)


def test_cli_diagram(tmp_path, capsys):
    out = tmp_path / "d" / "diagram.svg"
    assert main(["diagram", "--scenario", "fixed", "--out", str(out)]) == 0
    assert out.read_text().rstrip().endswith("</svg>")
    listing = json.loads((out.parent / "diagram.json").read_text())
    assert "giver_exchange_site" in listing["systems"]
    assert not (out.parent / "summary.json").exists()
    assert main(["diagram", "--out", str(tmp_path / "d.png")]) == 1
    assert "svg" in capsys.readouterr().err


def test_cli_simulate_defaults_write_summary_log_plots_and_replay(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate"]) == 0
    out = tmp_path / "out" / "simulate"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "moving" and summary["success"] is True
    with np.load(out / "log.npz") as log:
        assert log["giver_pose"].shape[1] == 7 and log["t"].size == log["giver_load"].size
        assert float(log["event_release"]) == pytest.approx(summary["events"]["release"],
                                                            abs=1e-3)
    for png in ("paths.png", "velocities.png", "wrist_forces.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = (out / "replay.html").read_text()
    assert "<html" in html.lower() and len(html) > 100_000
    assert "SUCCESS" in capsys.readouterr().out


def test_cli_simulate_reports_user_errors(tmp_path, capsys):
    assert main(["simulate", "--scenario", "nope", "--out", str(tmp_path)]) == 1
    assert "no scenario preset named 'nope'" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: soon\n")
    assert main(["simulate", "--scenario", str(bad), "--out", str(tmp_path)]) == 1
    assert "duration must be a number; got 'soon'" in capsys.readouterr().err
    assert main(["simulate", "--model", str(tmp_path / "none.npz"), "--no-html",
                 "--out", str(tmp_path)]) == 1
    assert "none.npz" in capsys.readouterr().err
