"""Record the short real-simulation traces under tests/data/ that the unit tests replay.

Run from the repository root: ``.venv/bin/python tests/data/record_handover_traces.py``.
Each trace is a simulated handover of a shipped scenario (optionally modified), sampled
every 5 ms: the giver's and the receiver's true hand poses (frame H, world), the giver's
wrist wrench at the arm-to-gripper weld (world, [torque; force], gripper weight
included), both wrists' load estimates along gravity, both arms' joint positions, the
contact force magnitudes on the object per group of bodies (contact results), the
giver's gripper command, the receiver's grasp phase, and the event times. Stored as
float32 in a compressed npz.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import LogVectorOutput

import handover_drake.scenario.builder as hb
from handover_drake.scenario import load_scenario
from handover_drake.scenario.station import set_initial_state
from handover_drake.systems.contacts import AddObjectContactForces

PERIOD = 0.005
HERE = Path(__file__).resolve().parent
GROUPS = ("giver_left_finger", "giver_right_finger", "giver_palm", "receiver_left_finger",
          "receiver_right_finger", "receiver_palm", "floor")


class WeldWrench(LeafSystem):
    """[torque; force] on a weld's child body at the joint frame, in world, N·m and N."""

    def __init__(self, joint):
        super().__init__()
        self._j = int(joint.index())
        self._c = int(joint.child_body().index())
        self._R = joint.frame_on_child().GetFixedPoseInBodyFrame().rotation().matrix()
        self._f = self.DeclareAbstractInputPort("reaction_forces",
                                                AbstractValue.Make([SpatialForce()]))
        self._x = self.DeclareAbstractInputPort("body_poses",
                                                AbstractValue.Make([RigidTransform()]))
        self.DeclareVectorOutputPort("wrench", 6, self._calc)

    def _calc(self, context, out):
        F = self._f.Eval(context)[self._j]
        R = self._x.Eval(context)[self._c].rotation().matrix() @ self._R
        out.SetFromVector(np.concatenate([R @ F.rotational(), R @ F.translational()]))


def record(name, scenario, duration):
    builder_cls = hb.DiagramBuilder
    extra = {}

    class Builder(builder_cls):  # adds the recorders before Build
        def Build(self):
            st = extra["station"]
            plant = st.plant
            body = lambda n, inst: plant.GetBodyByName(n, inst)  # noqa: E731
            groups = {
                "giver_left_finger": [body("left_finger", st.giver_gripper)],
                "giver_right_finger": [body("right_finger", st.giver_gripper)],
                "giver_palm": [body("palm", st.giver_gripper)],
                "receiver_left_finger": [body("left_finger", st.receiver_gripper)],
                "receiver_right_finger": [body("right_finger", st.receiver_gripper)],
                "receiver_palm": [body("palm", st.receiver_gripper)],
                "floor": [plant.world_body()],
            }
            assert tuple(groups) == GROUPS
            c = AddObjectContactForces(self, plant, st.object_body, groups, PERIOD)
            w = self.AddNamedSystem("giver_weld_wrench", WeldWrench(st.giver_weld))
            self.Connect(plant.get_reaction_forces_output_port(), w.GetInputPort(
                "reaction_forces"))
            self.Connect(plant.get_body_poses_output_port(), w.GetInputPort("body_poses"))
            extra["logs"] = {
                "contact_forces": LogVectorOutput(c.GetOutputPort("forces"), self, PERIOD),
                "giver_wrench": LogVectorOutput(w.GetOutputPort("wrench"), self, PERIOD),
            }
            return builder_cls.Build(self)

    orig_station = hb.st.add_station

    def add_station(builder, s):
        extra["station"] = orig_station(builder, s)
        return extra["station"]

    hb.DiagramBuilder, hb.st.add_station = Builder, add_station
    try:
        hd = hb.build_handover(scenario)
    finally:
        hb.DiagramBuilder, hb.st.add_station = builder_cls, orig_station
    for key, port in (
        ("giver_pose", hd.systems["giver_hand"].get_output_port()),
        ("receiver_pose", hd.systems["receiver_hand"].get_output_port()),
        ("giver_load", hd.systems["giver_load"].GetOutputPort("load")),
        ("receiver_load", hd.systems["receiver_load"].GetOutputPort("load")),
        ("receiver_phase", hd.systems["grasp_logic"].GetOutputPort("phase")),
        ("giver_grip", hd.systems["release"].GetOutputPort("grip")),
        ("giver_q", hd.station.plant.get_state_output_port(hd.station.giver_arm)),
        ("receiver_q", hd.station.plant.get_state_output_port(hd.station.receiver_arm)),
    ):
        extra["logs"][key] = port
    sim = Simulator(hd.diagram)
    root = sim.get_mutable_context()
    set_initial_state(hd.station, hd.station.plant.GetMyMutableContextFromRoot(root), hd.giver_q0,
                      hd.receiver_q0, scenario.giver.grip_below_centre, scenario.object_mass)
    rows = {k: [] for k in extra["logs"]}
    times = []
    sim.Initialize()
    t = 0.0
    while t < duration - 1e-9:
        t = round(t + PERIOD, 6)
        sim.AdvanceTo(t)
        times.append(t)
        for k, src in extra["logs"].items():
            if hasattr(src, "FindLog"):
                continue
            rows[k].append(np.array(src.Eval(hd.diagram.GetSubsystemContext(
                src.get_system(), root))))
    out = {"t": np.array(times)}
    for k in ("giver_q", "receiver_q"):
        rows[k] = [r[:7] for r in rows[k]]
    for k, src in extra["logs"].items():
        if hasattr(src, "FindLog"):
            log = src.FindLog(root)
            data = log.data().T
            ts = log.sample_times()
            idx = np.clip(np.searchsorted(ts, out["t"] - 1e-9), 0, len(ts) - 1)
            out[k] = data[idx]
        else:
            out[k] = np.array(rows[k])
    rel = hd.systems["release"].events(hd.systems["release"].GetMyContextFromRoot(root))
    rec = hd.systems["grasp_logic"].events(hd.systems["grasp_logic"].GetMyContextFromRoot(root))
    for k, v in {**{f"release_{a}": b for a, b in rel.items()},
                 **{f"receiver_{a}": b for a, b in rec.items()}}.items():
        out[f"event_{k}"] = np.float64(v)
    out["groups"] = np.array(GROUPS)
    out["object_weight"] = np.float64(hd.station.object_body.default_mass() * 9.81)
    arrays = {k: (v.astype(np.float32) if v.dtype == np.float64 and v.ndim else v)
              for k, v in out.items()}
    np.savez_compressed(HERE / f"trace_{name}.npz", **arrays)
    print(name, {k: v for k, v in out.items() if k.startswith("event_")})


if __name__ == "__main__":
    which = sys.argv[1:] or ["moving", "unreliable_receiver", "bases_far"]
    for name in which:
        if name == "bases_far":
            s = load_scenario("moving")
            s.receiver.base_xyz = [1.85, 0.25, 0.6]
            s.name = "bases_far"
            record(name, s, 5.0)
        else:
            s = load_scenario(name)
            record(name, s, 5.0 if name == "moving" else 4.0)
