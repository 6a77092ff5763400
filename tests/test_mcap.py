"""MCAP logs: every topic of a run's ``run.mcap`` read back with the ``mcap`` reader against
the run's own ``log.npz``; the round trip through ``mock-mocap --recording``; MCAP recordings
as demonstrations; the robot side's logs; ``sweep --record``; bad input.

One short simulation (``simulate --duration 2.5`` through the CLI) serves the module."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from mcap.reader import make_reader
from tolerances import assert_same_bits

from handover_drake.cli import main
from handover_drake.errors import DataError, HandoverError
from handover_drake.logs import read_messages, read_pose_topic, topics
from handover_drake.logs.mcap_writer import to_ns
from handover_drake.scenario.frames import GIVER_HAND_IN_GRASP, pose_from_config
from handover_drake.scenario.station import add_control_arm

#: Why a value read back from an MCAP file has the bits of the logged one.
ROUND_TRIP = "written to the MCAP file and read back"

DURATION = 2.5

#: What a simulated run must hold: topic -> schema (written here, not taken from the code).
SIMULATION_TOPICS = {
    "/tf": "foxglove.FrameTransforms",
    "/giver/hand_pose": "foxglove.PoseInFrame",
    "/receiver/hand_pose": "foxglove.PoseInFrame",
    "/object/pose": "foxglove.PoseInFrame",
    "/giver/perceived_receiver_hand": "foxglove.PoseInFrame",
    "/giver/perception": "handover_drake.Perception",
    "/giver/joint_states": "foxglove.JointStates",
    "/receiver/joint_states": "foxglove.JointStates",
    "/giver/wrist_wrench": "handover_drake.Wrench",
    "/receiver/wrist_wrench": "handover_drake.Wrench",
    "/giver/gripper": "handover_drake.Gripper",
    "/receiver/gripper": "handover_drake.Gripper",
    "/giver/ds_twist": "handover_drake.Twist",
    "/receiver/ds_twist": "handover_drake.Twist",
    "/giver/hand_twist": "handover_drake.Twist",
    "/receiver/hand_twist": "handover_drake.Twist",
    "/giver/release_phase": "handover_drake.Phase",
    "/receiver/grasp_phase": "handover_drake.Phase",
    "/events": "foxglove.Log",
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mcap") / "sim"
    assert main(["simulate", "--duration", str(DURATION), "--out", str(out), "--no-html",
                 "--no-plots"]) == 0
    with np.load(out / "log.npz") as z:
        log = {k: z[k] for k in z.files}
    return out, log


def _raw(path):
    """Every message with its schema name and channel topic, through the mcap reader."""
    with open(path, "rb") as f:
        return [(schema.name, channel.topic, channel.message_encoding, m)
                for schema, channel, m in make_reader(f).iter_messages()]


def _events(log) -> dict:
    return {k.removeprefix("event_"): float(v) for k, v in log.items()
            if k.startswith("event_") and math.isfinite(float(v))}


def test_every_topic_has_its_schema_one_message_per_sample_and_the_log_times(run):
    out, log = run
    msgs = _raw(out / "run.mcap")
    assert {topic for _, topic, _, _ in msgs} == set(SIMULATION_TOPICS)
    t_ns = to_ns(log["t"])
    for topic, schema in SIMULATION_TOPICS.items():
        mine = [(s, enc, m) for s, tp, enc, m in msgs if tp == topic]
        assert {s for s, _, _ in mine} == {schema}, topic
        assert {enc for _, enc, _ in mine} == {"protobuf" if schema.startswith("foxglove")
                                               else "json"}, topic
        times = np.array([m.log_time for _, _, m in mine])
        if topic == "/events":
            events = _events(log)
            expected = sorted([*to_ns(list(events.values())), t_ns[-1]])  # + the verdict
            assert times.tolist() == expected
        else:
            assert times.tolist() == t_ns.tolist(), topic  # one message per log sample
        # the simulation's clock only: publish time = log time
        assert [m.publish_time for _, _, m in mine] == times.tolist(), topic
    assert len(log["t"]) == int(DURATION / 0.01) + 1


def test_the_messages_hold_the_logged_values(run):
    out, log = run
    path = out / "run.mcap"
    for topic, key in (("/giver/hand_pose", "giver_pose"), ("/object/pose", "object_pose"),
                       ("/giver/perceived_receiver_hand", "perceived_receiver_pose")):
        track = read_pose_topic(path, topic)
        # bits copied: the doubles of the log are the doubles of the message
        assert_same_bits(np.hstack([track.p, track.Q]), log[key], why=ROUND_TRIP)
        assert track.frame_id == "world"
    (_, _, js), *_ = read_messages(path, "/giver/joint_states")
    assert [j.name for j in js.joints] == [f"joint_a{i}" for i in range(1, 8)]
    joints = np.array([[j.position for j in m.joints] + [j.velocity for j in m.joints]
                       for _, _, m in read_messages(path, "/giver/joint_states")])
    assert_same_bits(joints, log["giver_joints"], why=ROUND_TRIP)
    wrench = read_messages(path, "/receiver/wrist_wrench")
    force = np.array([[m["force"][k] for k in "xyz"] for _, _, m in wrench])
    assert_same_bits(force, log["receiver_wrist_wrench"][:, 3:], why=ROUND_TRIP)
    assert_same_bits([m["load_along_gravity"] for _, _, m in wrench], log["receiver_load"],
                     why=ROUND_TRIP)
    width = [m["width"] for _, _, m in read_messages(path, "/giver/gripper")]
    assert_same_bits(width, log["giver_gripper_width"][:, 0], why=ROUND_TRIP)
    twist = read_messages(path, "/giver/ds_twist")
    V = log["giver_twist_command"]
    assert_same_bits([m["linear"]["y"] for _, _, m in twist], V[:, 1], why=ROUND_TRIP)
    # |v| is computed when writing: within a few ulp of numpy's norm of the logged twist
    assert np.allclose([m["speed"] for _, _, m in twist], np.linalg.norm(V[:, :3], axis=1),
                       rtol=4e-16 * 4, atol=0)
    phases = read_messages(path, "/giver/release_phase")
    assert [m["phase"] for _, _, m in phases] == log["release_phase"].astype(int).tolist()
    seen = read_messages(path, "/giver/perception")
    assert [m["age"] for _, _, m in seen] == log["perceived_receiver_age"][:, 0].tolist()
    logs = [m for _, _, m in read_messages(path, "/events")]
    assert {m.name for m in logs} == {*_events(log), "verdict"}
    summary = json.loads((out / "summary.json").read_text())
    assert logs[-1].message.startswith(summary["verdict"]["status"])
    # the receiver's hand frame and its fixed wrist frame are in every /tf message
    (_, _, tf), *_ = read_messages(path, "/tf")
    assert {(x.parent_frame_id, x.child_frame_id) for x in tf.transforms} == {
        ("world", "giver_hand"), ("world", "receiver_hand"), ("world", "object"),
        ("giver_hand", "giver_wrist"), ("receiver_hand", "receiver_wrist")}
    assert summary["files"]["mcap"].endswith("run.mcap")


def test_wrist_frame_is_the_flange_of_the_plant():
    """The fixed hand-to-wrist transform of /tf is where the plant's flange (tool0) is."""
    from pydrake.math import RigidTransform

    from handover_drake.scenario.recording import wrist_in_hand
    from handover_drake.systems.poses import pose_from_vector

    plant, grasp = add_control_arm(RigidTransform())
    ctx = plant.CreateDefaultContext()
    X_WG = grasp.CalcPoseInWorld(ctx)
    X_WF = plant.GetFrameByName("tool0").CalcPoseInWorld(ctx)
    X_WH = X_WG @ GIVER_HAND_IN_GRASP
    X_WF_from_tf = X_WH @ pose_from_vector(wrist_in_hand(GIVER_HAND_IN_GRASP))
    # forward kinematics and one composed constant transform: metres, rounding only
    assert np.allclose(X_WF_from_tf.GetAsMatrix4(), X_WF.GetAsMatrix4(), atol=1e-12)


def test_round_trip_the_receiver_hand_through_mock_mocap(run):
    """A run's receiver hand read back from run.mcap and played by the mock mocap: each
    frame, decoded and turned into the world by the hardware station's MocapHandPose, is
    the pose that was written."""
    from pydrake.systems.analysis import Simulator

    from handover_drake.hardware.calibration import DEFAULT_CALIBRATION
    from handover_drake.hardware.lcmtypes import mocap_frame_t
    from handover_drake.hardware.mock_mocap import MocapPlayer
    from handover_drake.hardware.systems import MocapHandPose
    from handover_drake.scenario import load_scenario

    out, log = run
    scenario = load_scenario("moving")
    player = MocapPlayer(scenario, DEFAULT_CALIBRATION, out / "run.mcap")
    t = log["t"] - log["t"][0]
    assert np.allclose(player.t, t, rtol=0, atol=1e-9)  # ns log times, s arrays
    X_WB = pose_from_config(scenario.giver.base_xyz, scenario.giver.base_rpy_deg)
    tracked = MocapHandPose(X_WB @ DEFAULT_CALIBRATION.X_BM, DEFAULT_CALIBRATION.hand_body,
                            0.005)
    sim = Simulator(tracked)
    ctx = sim.get_mutable_context()
    port = tracked.GetInputPort("mocap_frame")
    played = []
    for k, tk in enumerate(t):
        msg = mocap_frame_t.decode(player.frame(float(tk), int(tk * 1e6)).encode())
        port.FixValue(ctx, msg)
        sim.AdvanceTo(0.005 * (k + 1))
        played.append(tracked.GetOutputPort("pose").Eval(ctx).copy())
    played = np.array(played)
    expected = log["receiver_pose"]
    # world -> mocap -> world: two rigid transforms of metre-scale poses (float rounding)
    assert np.max(np.abs(played[:, :3] - expected[:, :3])) < 1e-12
    sign = np.sign(np.sum(played[:, 3:] * expected[:, 3:], axis=1))[:, None]
    assert np.max(np.abs(sign * played[:, 3:] - expected[:, 3:])) < 1e-12


def test_mcap_recording_as_demonstrations(run, tmp_path):
    from handover_drake.data import giver_target_pose, load_demonstrations

    out, log = run
    (demo,) = load_demonstrations(out, "mcap")
    assert_same_bits(demo.p, log["giver_pose"][:, :3], why=ROUND_TRIP)
    p_d, Q_d = giver_target_pose(log["receiver_pose"][:, :3], log["receiver_pose"][:, 3:])
    # the receiver's samples are the hand's own times: interpolation returns them, then
    # one renormalisation of unit quaternions (rounding only)
    assert np.allclose(demo.target_positions(), p_d, rtol=0, atol=1e-12)
    assert np.allclose(demo.target_quaternions(), Q_d, rtol=0, atol=1e-12)
    (demo,) = load_demonstrations(out / "run.mcap", "mcap", topic="/receiver/hand_pose",
                                  target_topic="/object/pose")
    assert_same_bits(demo.p, log["receiver_pose"][:, :3], why=ROUND_TRIP)
    assert np.allclose(demo.target_positions(), log["object_pose"][:, :3], rtol=0, atol=1e-15)


def _write_ros2_pose_stamped(path, frame="mocap", n=50):
    from mcap_ros2.writer import Writer

    msgdef = ("std_msgs/Header header\ngeometry_msgs/Pose pose\n"
              "================================================================================\n"
              "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
              "================================================================================\n"
              "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
              "================================================================================\n"
              "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n"
              "================================================================================\n"
              "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
              "================================================================================\n"
              "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n")
    rng = np.random.default_rng(0)
    p = rng.normal(size=(n, 3))
    Q = rng.normal(size=(n, 4))
    Q /= np.linalg.norm(Q, axis=1, keepdims=True)
    with open(path, "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("geometry_msgs/msg/PoseStamped", msgdef)
        for i in range(n):
            ns = 1_700_000_000_000_000_000 + i * 8_333_333  # 120 Hz on the wall clock
            w.write_message("/mocap/taker_hand", schema, {
                "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                           "frame_id": frame},
                "pose": {"position": dict(zip("xyz", p[i], strict=True)),
                         "orientation": dict(zip("wxyz", Q[i], strict=True))}},
                log_time=ns, publish_time=ns)
        w.finish()
    return p, Q


def test_a_ros2_pose_stamped_recording_is_played_in_the_mocap_frame(tmp_path):
    """A lab's own recording (ROS 2 PoseStamped in the mocap frame) read and played as it
    was recorded: the published frames carry its poses."""
    from handover_drake.hardware.calibration import DEFAULT_CALIBRATION
    from handover_drake.hardware.mock_mocap import MocapPlayer
    from handover_drake.hardware.systems import mocap_body_pose
    from handover_drake.scenario import load_scenario
    from handover_drake.systems.poses import pose_vector

    path = tmp_path / "lab.mcap"
    p, Q = _write_ros2_pose_stamped(path)
    track = read_pose_topic(path, "/mocap/taker_hand")
    assert_same_bits(track.p, p, why=ROUND_TRIP)
    assert_same_bits(track.Q, Q, why=ROUND_TRIP)
    assert track.frame_id == "mocap"
    assert_same_bits(np.diff(track.log_time_ns), np.full(49, 8_333_333),
                     why="integer nanosecond stamps")
    assert np.allclose(np.diff(track.t), 8_333_333e-9, rtol=0, atol=1e-15)
    player = MocapPlayer(load_scenario("replay_human"), DEFAULT_CALIBRATION, path,
                         topic="/mocap/taker_hand")
    for i in (0, 17, 49):
        X, ok = mocap_body_pose(player.frame(float(player.t[i]), 0), "receiver_hand")
        got = pose_vector(X)
        q = Q[i] * np.sign(Q[i][0])  # pose_vector gives qw >= 0
        # mocap -> world -> mocap through the calibration: float rounding only
        assert ok and np.allclose(got, np.concatenate([p[i], q]), rtol=0, atol=1e-12)


def test_train_reads_an_mcap_folder_with_named_topics(tmp_path):
    """``train --format mcap`` with a user's topic names: two recordings, a hand and a
    receiver hand topic of its own names."""
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
    from mcap_protobuf.writer import Writer

    from handover_drake.data import synthetic_handovers
    from handover_drake.logs.mcap_writer import _set_pose

    demos = synthetic_handovers(4, seed=3)
    for k, d in enumerate(demos):
        with open(tmp_path / f"take_{k}.mcap", "wb") as f:
            w = Writer(f)
            for i, ti in enumerate(d.t):
                ns = round(ti * 1e9)
                for topic, pose in (("/lab/giver", np.concatenate([d.p[i], d.Q[i]])),
                                    ("/lab/target", np.concatenate([
                                        d.target_positions()[i], d.target_quaternions()[i]]))):
                    msg = PoseInFrame(frame_id="lab")
                    _set_pose(msg.pose.position, msg.pose.orientation, pose.tolist())
                    w.write_message(topic, msg, log_time=ns, publish_time=ns)
            w.finish()
    model = tmp_path / "m.npz"
    assert main(["train", "--data", str(tmp_path), "--format", "mcap", "--topic", "/lab/giver",
                 "--target-topic", "/lab/target", "--out", str(model), "--components", "2",
                 "--epsilon", "0.05", "--metric", "identity", "--gating", "joint"]) == 0
    summary = json.loads(model.with_suffix(".json").read_text())
    assert summary["format"] == "mcap" and summary["target_topic"] == "/lab/target"
    assert summary["data_info"]["n_demos"] == 4


def test_robot_side_logs_on_the_robot_clock_with_the_wall_time(tmp_path):
    """An in-process handover (mock robot, mock mocap with a dropout, controller) for 1.2 s:
    both logs have one message per logged sample at the loggers' times, the wall time as
    publish time, and the perceived hand's dropout."""
    import time

    from handover_drake.hardware.inprocess import start_in_process
    from handover_drake.hardware.recording import hardware_run_record, mock_robot_record
    from handover_drake.logs import write_run_mcap
    from handover_drake.scenario import load_scenario

    wall0 = time.time()
    run = start_in_process(load_scenario("replay_human"), dropouts=[(0.5, 0.3)])
    mock_clock = []
    run.advance_to(1.2, on_step=lambda r: mock_clock.append(
        (r.mock_simulator.get_context().get_time(), time.time())))
    hw = write_run_mcap(tmp_path / "hw.mcap", hardware_run_record(run.loop, "replay_human"))
    mock = write_run_mcap(tmp_path / "mock.mcap", mock_robot_record(
        run.mock, run.mock_simulator.get_context(), mock_clock))
    wall1 = time.time()
    t_hw = run.loop.controller.loggers["giver_pose"].FindLog(run.loop.context).sample_times()
    for path, topics_expected in (
            (hw, {"/tf", "/giver/hand_pose", "/giver/perceived_receiver_hand",
                  "/giver/perception", "/giver/joint_states", "/giver/wrist_wrench",
                  "/giver/gripper", "/giver/ds_twist", "/giver/release_phase", "/wall_clock"}),
            (mock, {"/tf", "/giver/hand_pose", "/receiver/hand_pose", "/object/pose",
                    "/giver/joint_states", "/giver/gripper", "/receiver/gripper",
                    "/receiver/grasp_phase", "/wall_clock"})):
        info = topics(path)
        assert set(info) == topics_expected, path.name
        counts = {i.count for i in info.values()}
        assert len(counts) == 1 and counts.pop() > 100, path.name  # 10 ms samples of 1.2 s
        msgs = _raw(path)
        log_t = np.array([m.log_time for _, tp, _, m in msgs if tp == "/giver/hand_pose"])
        pub = np.array([m.publish_time for _, tp, _, m in msgs if tp == "/giver/hand_pose"])
        assert np.all(np.diff(log_t) > 0) and np.all(np.diff(pub) >= 0)
        assert wall0 * 1e9 <= pub[0] and pub[-1] <= wall1 * 1e9  # the wall clock's ns
        wall = read_messages(path, "/wall_clock")
        assert [w["wall_time"]["sec"] * 10**9 + w["wall_time"]["nsec"]
                for _, _, w in wall] == pub.tolist()
    assert [m.log_time for _, tp, _, m in _raw(hw) if tp == "/giver/hand_pose"] == \
        to_ns(t_hw).tolist()
    seen = read_messages(hw, "/giver/perception")
    # (before the first pose arrives its age is unknown: not tracking either)
    lost = [ns * 1e-9 for ns, _, m in seen if not m["tracking"] and ns > 0.3e9]
    # no pose for 0.3 s from 0.5 s: the pose is older than the watchdog's 0.1 s inside it
    assert lost and 0.6 <= lost[0] <= 0.65 and 0.75 <= lost[-1] <= 0.85


def test_sweep_record_writes_one_log_per_episode_and_resumes(tmp_path):
    import dataclasses

    from handover_drake.apps.sweep import run_sweep
    from handover_drake.scenario import load_scenario

    s = dataclasses.replace(load_scenario("moving"), duration=0.3)
    out = tmp_path / "sw"
    r = run_sweep(s, 1, out=out, progress=False)
    assert "recordings" not in r.summary
    r = run_sweep(s, 2, out=out, progress=False, record=True)
    assert r.summary["recordings"] == {"folder": "recordings", "count": 1,
                                       "episodes_without_recording": [0]}
    assert sorted(p.name for p in (out / "recordings").iterdir()) == ["episode_00001.mcap"]
    r = run_sweep(s, 3, out=out, progress=False, record=True)
    assert [row["episode"] for row in r.rows] == ["0", "1", "2"]
    assert r.summary["recordings"]["count"] == 2
    info = topics(out / "recordings" / "episode_00002.mcap")
    assert info["/giver/hand_pose"].count == 31  # 0.3 s at 10 ms, both ends
    with pytest.raises(HandoverError, match=r"--record .* needs --episode simulate"):
        run_sweep(s, 3, out=tmp_path / "k", progress=False, record=True, episode="kinematic")


def test_view_mcap_draws_the_panels_from_the_mcap_alone(run, tmp_path):
    out, _ = run
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / "run.mcap").write_bytes((out / "run.mcap").read_bytes())  # no log.npz beside it
    assert main(["view-mcap", str(lone / "run.mcap")]) == 0
    png = (lone / "panels.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


# -- bad input: one line each ---------------------------------------------------------------


def test_bad_mcap_inputs_name_the_problem(run, tmp_path, capsys):
    out, _ = run
    good = out / "run.mcap"
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording\n")
    truncated = tmp_path / "cut.mcap"
    truncated.write_bytes(good.read_bytes()[:3000])
    cases = [
        (lambda: read_pose_topic(tmp_path / "none.mcap", "/a"), "no such MCAP file"),
        (lambda: read_pose_topic(text, "/a"), "not an MCAP file"),
        (lambda: read_pose_topic(good, "/receiver/hand"), "has no topic '/receiver/hand'; its "
         "topics: /events"),
        (lambda: read_pose_topic(good, "/giver/joint_states"), "has schema "
         "foxglove.JointStates, not a pose"),
        (lambda: read_pose_topic(truncated, "/giver/hand_pose"), "not a readable MCAP file"),
    ]
    for call, message in cases:
        with pytest.raises(DataError, match=message.replace("(", r"\(").replace(")", r"\)")):
            call()
    for argv, message in (
            (["mock-mocap", "--recording", str(good), "--topic", "/giver/joint_states"],
             "has schema foxglove.JointStates, not a pose"),
            (["mock-mocap", "--recording", str(text)], "not an MCAP file"),
            (["train", "--data", str(text), "--format", "mcap", "--out",
              str(tmp_path / "m.npz")], "not an MCAP file"),
            (["train", "--data", str(good), "--format", "csv", "--topic", "/a", "--out",
              str(tmp_path / "m.npz")], "--format csv cannot be combined with --topic"),
            (["view-mcap", str(text)], "not an MCAP file")):
        assert main(argv) == 1, argv
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and message in err, (argv, err)


def test_the_foxglove_layout_names_topics_and_fields_a_run_has(run):
    """Every message path of docs/foxglove/handover_layout.json is a field of a message of
    the simulated run's topics (a renamed topic or field breaks the layout)."""
    from pathlib import Path

    out, _ = run
    layout = json.loads((Path(__file__).resolve().parents[1] / "docs" / "foxglove" /
                         "handover_layout.json").read_text())
    paths = [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", [])]
    paths += list(layout["configById"]["3D!handover"]["topics"])
    paths += [cfg["topicToRender"] for cfg in layout["configById"].values()
              if "topicToRender" in cfg]
    assert len(paths) >= 10
    for value in paths:
        topic, _, field = value.partition(".")
        assert topic in SIMULATION_TOPICS, value
        if field:
            (_, _, msg), *_ = read_messages(out / "run.mcap", topic)
            for key in field.split("."):
                assert key in msg, value
                msg = msg[key]
