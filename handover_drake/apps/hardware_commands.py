"""The hardware commands of the CLI: ``hardware``, ``mock-robot``, ``mock-mocap``,
``calibrate`` (arguments only; the work is done by the library)."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from handover_drake.errors import HandoverError
from handover_drake.hardware import channels as ch


def _lcm(url: str):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from pydrake.lcm import DrakeLcm

    try:
        return DrakeLcm(url)
    except RuntimeError as exc:
        raise HandoverError(
            f"cannot open the LCM bus {url!r}: {str(exc).splitlines()[0]}; use a URL such as "
            f"{ch.DEFAULT_LCM_URL} (UDP multicast needs a multicast route, e.g. on loopback: "
            "`ip route add 224.0.0.0/4 dev lo`)"
        ) from None


def _calibration(path):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.hardware.calibration import DEFAULT_CALIBRATION, load_calibration

    return DEFAULT_CALIBRATION if path is None else load_calibration(path)


def _hardware_config(args):
    """The :class:`HardwareConfig` of ``--hardware-config`` with the command-line overrides."""
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.hardware.config import HardwareConfig, load_hardware_config

    config = (HardwareConfig() if args.hardware_config is None
              else load_hardware_config(args.hardware_config))
    overrides = {k: getattr(args, k) for k in ("max_pose_age", "max_status_age", "ft_channel")
                 if getattr(args, k, None) is not None}
    return dataclasses.replace(config, **overrides).check()


def _add_config_options(p):
    p.add_argument("--hardware-config", default=None, metavar="FILE",
                   help="hardware settings YAML (HardwareConfig: watchdog ages, limits, F/T "
                   "sensor); the options below override it")
    p.add_argument("--ft-channel", default=None, metavar="CHANNEL",
                   help="lcmt_force_torque channel of a wrist F/T sensor (e.g. "
                   f"{ch.WRIST_FT}); default: none, the wrist load comes from the status's "
                   "external joint torques")


def _common(p, scenario_default="replay_human"):
    p.add_argument("--lcm-url", default=ch.DEFAULT_LCM_URL,
                   help=f"LCM URL (default {ch.DEFAULT_LCM_URL}: this host only)")
    p.add_argument("--scenario", default=scenario_default,
                   help="scenario preset or YAML file (default: replay_human)")
    p.add_argument("--calibration", default=None,
                   help="mocap calibration YAML (default: the mock mocap's built-in one)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many s")


def _add_hardware(sub):
    p = sub.add_parser("hardware", help="the giver's controllers on a real or mock robot over LCM")
    _common(p)
    p.add_argument("--model", default=None, help="pose DS model (default: the shipped one)")
    _add_config_options(p)
    p.add_argument("--max-pose-age", type=float, default=None,
                   help="hand pose age (s) beyond which the giver decelerates and holds "
                   "(default 0.1)")
    p.add_argument("--max-status-age", type=float, default=None,
                   help="robot status age (s, wall clock) beyond which the commands hold "
                   "(default 0.05)")
    p.add_argument("--log-period", type=float, default=1.0,
                   help="print the message rates and ages every this many s (robot time)")
    p.add_argument("--status-timeout", type=float, default=10.0,
                   help="wait this long (s) for the robot's first status")
    p.add_argument("--out", default="out/hardware", help="output folder (summary.json)")
    p.set_defaults(run=_run_hardware)


def _run_hardware(args):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.fileio import write_json
    from handover_drake.hardware.station import (
        HardwareControllerLoop,
        SigintStop,
        build_hardware_controller,
        latency_summary,
        released_after_load_transfer,
        wait_for_status,
    )
    from handover_drake.scenario import load_scenario
    from handover_drake.systems.release import ReleasePhase

    scenario = load_scenario(args.scenario)
    calibration = _calibration(args.calibration)
    config = _hardware_config(args)
    lcm = _lcm(args.lcm_url)
    print(f"waiting for {ch.IIWA_STATUS} on {args.lcm_url} ...", flush=True)
    status = wait_for_status(lcm, args.status_timeout)
    q0 = np.asarray(status.joint_position_measured, float)
    print(f"robot at q = {np.degrees(q0).round(1).tolist()}°; first command = this position",
          flush=True)
    print("wrist load from " + (f"the F/T sensor on {config.ft_channel}" if config.ft_channel
                                else "the status's external joint torques"), flush=True)
    controller = build_hardware_controller(lcm, scenario, calibration, q0, args.model, config)
    loop = HardwareControllerLoop(lcm, controller)
    with SigintStop() as sigint:
        reason = loop.run_realtime(args.duration, should_stop=lambda: sigint.requested,
                                   log=lambda m: print(m, flush=True),
                                   log_period=args.log_period)
    out = Path(args.out)
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.hardware.recording import hardware_run_record
    from handover_drake.logs import write_run_mcap

    write_run_mcap(out / "run.mcap", hardware_run_record(loop, scenario.name))
    rel = controller.release
    events = rel.events(rel.GetMyContextFromRoot(loop.context))
    summary = {
        "command": "hardware", "lcm_url": args.lcm_url, "scenario": scenario.name,
        "ended": reason, "time_s": loop.time, "release_phase": loop.release_phase(),
        "release_phase_name": ReleasePhase(loop.release_phase()).name.lower(),
        "released_after_load_transfer": released_after_load_transfer(events),
        "events": {k: (None if not np.isfinite(v) else float(v)) for k, v in events.items()},
        "status_to_command_latency": latency_summary(loop.latencies),
        "cycle_time": latency_summary(loop.cycle_times),
        "status_to_command_compute": latency_summary(loop.command_times),
        "safety": loop.safety(), "commands_sent": controller.station.command_publisher.sent,
        "first_status_q_rad": q0.tolist(),
        "wrist_load_source": config.ft_channel or "joint_torque_external",
        "messages": {c: n for c, n in loop.monitor.counts.items()},
        "files": {"mcap": str(out / "run.mcap")},
    }
    write_json(out / "summary.json", summary)
    lat = summary["status_to_command_latency"]
    print(f"ended: {reason} at t = {loop.time:.2f} s; release phase {loop.release_status()}; "
          f"status-to-command latency median {lat['median_ms'] or 0:.3f} ms, p99 "
          f"{lat['p99_ms'] or 0:.2f} ms")
    print(f"wrote {out / 'summary.json'} and {out / 'run.mcap'}")
    return 0


def _add_mock_robot(sub):
    p = sub.add_parser("mock-robot", help="a simulated arm, gripper, object and person speaking "
                       "the robot's LCM messages")
    _common(p)
    _add_config_options(p)
    p.add_argument("--out", default="out/mock-robot", help="output folder (summary.json)")
    p.set_defaults(run=_run_mock_robot)


def _run_mock_robot(args):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from pydrake.systems.analysis import Simulator

    from handover_drake.fileio import write_json
    from handover_drake.hardware.mock_robot import (
        build_mock_robot,
        hand_distance,
        handover_outcome,
    )
    from handover_drake.hardware.station import SigintStop
    from handover_drake.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    config = _hardware_config(args)
    lcm = _lcm(args.lcm_url)
    mock = build_mock_robot(lcm, scenario, _calibration(args.calibration),
                            ft_channel=config.ft_channel, X_FS=config.X_FS)
    sim = Simulator(mock.diagram)
    mock.set_initial_state(sim.get_mutable_context())
    sim.set_target_realtime_rate(1.0)
    sim.Initialize()
    ft = f", {config.ft_channel} (wrist F/T)" if config.ft_channel else ""
    print(f"mock robot on {args.lcm_url}: publishing {ch.IIWA_STATUS}, {ch.WSG_STATUS}{ft}; "
          f"reading {ch.IIWA_COMMAND}, {ch.WSG_COMMAND}, {ch.MOCAP}", flush=True)
    start = time.monotonic()
    d0 = hand_distance(mock, sim.get_context())
    wall_clock = []  # (simulated time, wall time): the MCAP log's wall time alongside
    with SigintStop() as sigint:
        while not sigint.requested:
            t = sim.get_context().get_time() + 0.05
            if args.duration is not None and t > args.duration:
                break
            wall_clock.append((sim.get_context().get_time(), time.time()))
            sim.AdvanceTo(t)
    outcome = handover_outcome(mock, sim.get_context())
    outcome["hand_distance_m"] = {"start": d0, "end": hand_distance(mock, sim.get_context())}
    t_sim, wall = sim.get_context().get_time(), time.monotonic() - start
    out = Path(args.out)
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.hardware.recording import mock_robot_record
    from handover_drake.logs import write_run_mcap

    write_run_mcap(out / "run.mcap", mock_robot_record(mock, sim.get_context(), wall_clock))
    summary = {"command": "mock-robot", "lcm_url": args.lcm_url, "scenario": scenario.name,
               "simulated_s": t_sim, "wall_s": wall, "outcome": outcome,
               "files": {"mcap": str(out / "run.mcap")}}
    write_json(out / "summary.json", summary)
    print(f"simulated {t_sim:.2f} s in {wall:.2f} s; handed over: {outcome['success']} "
          f"(object in the person's grip {outcome['object_in_receiver_grip']}, robot's "
          f"gripper open {outcome['giver_open']})")
    return 0


def _add_mock_mocap(sub):
    p = sub.add_parser("mock-mocap", help="play a recorded human hand on the mocap channel")
    _common(p)
    p.add_argument("--recording", default=None,
                   help="npz with t, taker_p, taker_Q, giver_p (default: the shipped KTH "
                   "excerpt), or an .mcap file whose --topic is played as recorded")
    p.add_argument("--topic", default=None,
                   help="the hand pose topic of an .mcap --recording (default "
                   "/receiver/hand_pose; foxglove.PoseInFrame, FrameTransform or ROS 2 "
                   "PoseStamped/TransformStamped)")
    p.add_argument("--recording-frame", choices=("world", "mocap"), default=None,
                   help="the frame of the .mcap poses (default: the topic's frame id): world "
                   "(converted through the calibration) or mocap (published as they are)")
    p.add_argument("--dropout", nargs=2, type=float, action="append", default=[],
                   metavar=("START", "LENGTH"), help="publish nothing from START for LENGTH s")
    p.set_defaults(run=_run_mock_mocap)


def _run_mock_mocap(args):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.hardware.mock_mocap import (
        DEFAULT_MCAP_TOPIC,
        MOCAP_RATE,
        MocapPlayer,
        is_mcap,
        run_mock_mocap,
    )
    from handover_drake.hardware.station import SigintStop
    from handover_drake.scenario import load_scenario

    if args.recording is not None and not Path(args.recording).is_file():
        raise HandoverError(f"recording {args.recording} not found")
    if not is_mcap(args.recording) and (args.topic or args.recording_frame):
        raise HandoverError("--topic and --recording-frame choose what an .mcap --recording "
                            "plays; give an .mcap file or drop them")
    scenario = load_scenario(args.scenario)
    player = MocapPlayer(scenario, _calibration(args.calibration), args.recording,
                         dropouts=args.dropout, topic=args.topic or DEFAULT_MCAP_TOPIC,
                         recording_frame=args.recording_frame)
    lcm = _lcm(args.lcm_url)
    print(f"mock mocap on {args.lcm_url}: {ch.MOCAP} at {MOCAP_RATE:g} Hz, body "
          f"{player.body!r}, {player.t[-1]:.2f} s of recording then held", flush=True)
    with SigintStop() as sigint:
        sent = run_mock_mocap(lcm, player, args.duration, should_stop=lambda: sigint.requested)
    print(f"published {sent} frames")
    return 0


def _add_calibrate(sub):
    p = sub.add_parser("calibrate", help="estimate the mocap-to-robot calibration from "
                       "recorded point pairs")
    p.add_argument("--points", required=True,
                   help="CSV with header mx,my,mz,bx,by,bz: one point in mocap and base frames")
    p.add_argument("--out", required=True, help="calibration YAML to write")
    p.add_argument("--hand-body", default="receiver_hand",
                   help="the mocap rigid body that is the receiver's hand")
    p.set_defaults(run=_run_calibrate)


def _run_calibrate(args):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.hardware.calibration import calibrate_from_file

    s = calibrate_from_file(args.points, args.out, args.hand_body)
    print(f"{s['num_points']} point pairs: RMS residual {1e3 * s['rms_residual_m']:.2f} mm "
          f"(max {1e3 * s['max_residual_m']:.2f} mm); mocap in base xyz "
          f"{[round(v, 4) for v in s['mocap_in_base']['xyz']]} m, rpy "
          f"{[round(v, 2) for v in s['mocap_in_base']['rpy_deg']]}°")
    print(f"wrote {args.out}")
    return 0


def _add_live(sub):
    p = sub.add_parser("live", help="the receiver's hand as Meshcat sliders; the giver adapts "
                       "in real time (mock robot and controller in one process)")
    p.add_argument("--scenario", default="replay_human",
                   help="scenario preset or YAML file (default: replay_human)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many s")
    p.set_defaults(run=_run_live)


def _run_live(args):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from pydrake.geometry import StartMeshcat

    from handover_drake.hardware.live import run_live, start_live
    from handover_drake.hardware.mock_robot import handover_outcome
    from handover_drake.hardware.station import SigintStop
    from handover_drake.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    meshcat = StartMeshcat()
    run = start_live(scenario, meshcat)
    print(f"open {meshcat.web_url()} and move the hand with the sliders; Ctrl-C ends", flush=True)
    with SigintStop() as sigint:
        t = run_live(run, args.duration, should_stop=lambda: sigint.requested)
    outcome = handover_outcome(run.mock, run.mock_simulator.get_context())
    print(f"ran {t:.1f} s; handed over: {outcome['success']}")
    return 0


#: (add-arguments functions) in the order of --help.
HARDWARE_COMMANDS = [_add_hardware, _add_mock_robot, _add_mock_mocap, _add_calibrate, _add_live]
HARDWARE_COMMAND_NAMES = ("hardware", "mock-robot", "mock-mocap", "calibrate", "live")
