"""Record the short real-simulation traces under tests/data/ that the unit tests replay.

Run from the repository root: ``.venv/bin/python tests/data/record_handover_traces.py
[NAME ...] [--out DIR]`` (default: every trace, into tests/data/).
Each trace is a simulated handover of a shipped scenario (optionally modified), sampled
every 5 ms: the giver's and the receiver's true hand poses (frame H, world), the giver's
wrist wrench at the arm-to-gripper weld (the station's ``giver.wrist_wrench``: world,
[torque; force], gripper weight included), both wrists' load estimates along gravity,
both arms' joint positions, the contact force magnitudes on the object per group of
bodies (contact results), the giver's gripper command, the receiver's grasp phase, and
the event times. Stored as float32 in a compressed npz.

The committed traces are those of an earlier simulation (moving released at 2.145 s,
now 1.528 s; bases_far's hands never met, now they do) and the tests that replay them
hold that simulation's instants (tracking-loss windows, the hands that never meet): write
new ones with ``--out`` and re-derive those tests before replacing them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

import handover_drake.scenario.builder as hb
from handover_drake.scenario import load_scenario
from handover_drake.scenario.station import set_initial_state

PERIOD = 0.005
HERE = Path(__file__).resolve().parent
#: The contact groups of the handover diagram (``floor``: the world, table and pedestals).
GROUPS = hb.CONTACT_GROUPS


def record(name, scenario, duration, out_dir=HERE):
    """Simulate ``scenario`` for ``duration`` s and write ``out_dir/trace_{name}.npz``."""
    period = hb.LOG_PERIOD
    hb.LOG_PERIOD = PERIOD  # the object's contact forces (and the log) every 5 ms
    try:
        hd = hb.build_handover(scenario)
    finally:
        hb.LOG_PERIOD = period
    sd, gd, rd = hd.station.diagram, hd.giver.diagram, hd.receiver.diagram
    ports = {
        "giver_pose": sd.GetOutputPort("giver.hand_pose"),
        "receiver_pose": sd.GetOutputPort("receiver.hand_pose"),
        "giver_wrench": sd.GetOutputPort("giver.wrist_wrench"),
        "giver_load": gd.GetOutputPort("load"),
        "receiver_load": rd.GetOutputPort("load"),
        "receiver_phase": rd.GetOutputPort("phase"),
        "giver_grip": hd.giver.release.GetOutputPort("grip"),
        "giver_q": sd.GetOutputPort("giver.state_estimated"),
        "receiver_q": sd.GetOutputPort("receiver.state_estimated"),
        "contact_forces": hd.diagram.GetSubsystemByName("object_contact_forces")
        .GetOutputPort("forces"),
    }
    sim = Simulator(hd.diagram)
    root = sim.get_mutable_context()
    set_initial_state(hd.station, hd.station.plant.GetMyMutableContextFromRoot(root), hd.giver.q0,
                      hd.receiver.q0, scenario.giver.grip_below_centre, scenario.object_mass)
    rows = {k: [] for k in ports}
    times = []
    sim.Initialize()
    t = 0.0
    while t < duration - 1e-9:
        t = round(t + PERIOD, 6)
        sim.AdvanceTo(t)
        times.append(t)
        for k, port in ports.items():
            rows[k].append(np.array(port.Eval(port.get_system().GetMyContextFromRoot(root))))
    out = {"t": np.array(times), **{k: np.array(v) for k, v in rows.items()}}
    for k in ("giver_q", "receiver_q"):
        out[k] = out[k][:, :7]
    rel = hd.giver.release.events(hd.giver.release.GetMyContextFromRoot(root))
    rec = hd.receiver.grasp_logic.events(hd.receiver.grasp_logic.GetMyContextFromRoot(root))
    for k, v in {**{f"release_{a}": b for a, b in rel.items()},
                 **{f"receiver_{a}": b for a, b in rec.items()}}.items():
        out[f"event_{k}"] = np.float64(v)
    out["groups"] = np.array(GROUPS)
    out["object_weight"] = np.float64(hd.station.object_body.default_mass() * 9.81)
    arrays = {k: (v.astype(np.float32) if v.dtype == np.float64 and v.ndim else v)
              for k, v in out.items()}
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    np.savez_compressed(Path(out_dir) / f"trace_{name}.npz", **arrays)
    print(name, {k: v for k, v in out.items() if k.startswith("event_")})


if __name__ == "__main__":
    args = sys.argv[1:]
    out_dir = HERE
    if "--out" in args:  # e.g. to compare with the committed traces first
        i = args.index("--out")
        out_dir, args = Path(args[i + 1]), args[:i] + args[i + 2:]
    which = args or ["moving", "unreliable_receiver", "bases_far"]
    for name in which:
        if name == "bases_far":
            s = load_scenario("moving")
            s.receiver.base_xyz = [1.85, 0.25, 0.6]
            s.name = "bases_far"
            record(name, s, 5.0, out_dir)
        else:
            s = load_scenario(name)
            record(name, s, 5.0 if name == "moving" else 4.0, out_dir)
