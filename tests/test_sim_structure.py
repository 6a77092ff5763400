"""The diagram as Drake users build it: a station with named ports, one controller per arm.

The controllers see only the station's ports (a hardware station exports the same), the
depth-1 drawing shows the three subdiagrams and the depth-2 drawing their insides, and
every tunable of the release, grasp and receiver logic comes from the scenario.
"""

import numpy as np
import pytest
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator

from handover_drake.scenario.builder import all_systems, build_handover
from handover_drake.scenario.config import load_scenario, scenario_from_yaml
from handover_drake.scenario.controller_parts import ArmConstants, load_pose_ds
from handover_drake.scenario.frames import pose_from_config
from handover_drake.scenario.giver_controller import MakeGiverController
from handover_drake.scenario.station import MakeStation, set_initial_state
from handover_drake.systems import pose_vector

LEAVES = ("plant", "scene_graph", "giver_ds", "release_logic", "giver_diff_ik",
          "receiver_grasp_logic", "giver_wrist_load", "giver_coordinator")
ARM_PORTS = {
    "inputs": ["desired_state", "feedforward_torque", "gripper.desired_state"],
    "outputs": ["state_estimated", "wrist_wrench", "gripper.state", "gripper.force",
                "gripper.width", "hand_pose"],
}


@pytest.fixture(scope="module")
def moving():
    return build_handover(load_scenario("moving"))


def _names(system, kind):
    n = system.num_input_ports() if kind == "inputs" else system.num_output_ports()
    port = system.get_input_port if kind == "inputs" else system.get_output_port
    return [port(i).get_name() for i in range(n)]


def test_station_exports_the_documented_ports(moving):
    station = moving.station.diagram
    for kind in ("inputs", "outputs"):
        expected = [f"{arm}.{p}" for arm in ("giver", "receiver") for p in ARM_PORTS[kind]]
        if kind == "outputs":
            expected += ["object_pose", "contact_results", "body_poses", "query_object"]
        assert _names(station, kind) == expected
    sizes = {n: station.GetOutputPort(n).size() for n in ("giver.state_estimated",
             "giver.wrist_wrench", "giver.hand_pose", "receiver.gripper.state")}
    assert sizes == {"giver.state_estimated": 14, "giver.wrist_wrench": 6,
                     "giver.hand_pose": 7, "receiver.gripper.state": 4}


def test_depth_one_shows_station_and_controllers_depth_two_their_insides(moving):
    top = {s.get_name() for s in moving.diagram.GetSystems()}
    assert {"station", "giver_controller", "receiver_controller"} <= top
    shallow = moving.diagram.GetGraphvizString(max_depth=1)
    deep = moving.diagram.GetGraphvizString(max_depth=2)
    for name in ("station", "giver_controller", "receiver_controller"):
        assert name in shallow and name in deep
    for leaf in LEAVES:
        assert leaf not in shallow, leaf
        assert leaf in deep, leaf


def test_controllers_hold_no_plant_and_run_without_a_station():
    s = load_scenario("moving")
    hd = build_handover(s)
    for controller in (hd.giver, hd.receiver):
        inside = all_systems(controller.diagram)
        assert not [x for x in inside if isinstance(x, MultibodyPlant | SceneGraph)]
    # The giver's controller alone, its inputs fixed as a hardware station would give them.
    station = MakeStation(s)
    giver = MakeGiverController(s, load_pose_ds(None, s, 1.0), ArmConstants.of(station, "giver"))
    ctx = giver.diagram.CreateDefaultContext()
    hand = np.array([0.55, 0.05, 0.66, 1.0, 0.0, 0.0, 0.0])
    fixed = {"hand_pose": hand, "receiver_hand_pose": pose_vector(pose_from_config(
        [0.9, 0.0, 1.0], [0, 0, 0])), "wrist_wrench": [0, 0, 0, 0, 0, 9.0],
        "gripper.state": np.r_[station.finger_positions(True), 0.0, 0.0]}
    # What a robot has, and nothing else: its hand (joints, its fingers), its wrist, its
    # camera's view.
    assert {giver.diagram.get_input_port(i).get_name()
            for i in range(giver.diagram.num_input_ports())} == set(fixed)
    for port, value in fixed.items():
        giver.diagram.GetInputPort(port).FixValue(ctx, value)
    Simulator(giver.diagram, ctx).AdvanceTo(0.1)
    q = giver.diagram.GetOutputPort("desired_state").Eval(ctx)
    assert q.shape == (14,) and np.abs(q[:7] - giver.q0).max() > 1e-4  # the arm is driven
    assert giver.diagram.GetOutputPort("load").Eval(ctx)[0] == pytest.approx(
        9.0 - station.gripper_mass * 9.81, abs=1e-6)


@pytest.mark.parametrize("name", ["moving", "fixed", "mixed", "replay_human", "pose_changes"])
def test_no_receiver_side_output_reaches_the_giver(name):
    from handover_drake.scenario.wiring import connections, cross_reads

    hd = build_handover(load_scenario(name))
    assert cross_reads(hd.diagram) == []
    # ... and the check would see one: the receiver's controller feeds the station.
    wires = connections(hd.diagram)
    assert any(c[0][0].startswith("receiver") and c[2] == ("station",) for c in wires)
    # The giver's inputs all come from the station (plant sensors and the true hand pose
    # its camera looks at).
    giver = [c for c in wires if c[2] == ("giver_controller",)]
    assert giver and all(c[0] == ("station",) for c in giver)


def test_every_logic_tunable_comes_from_the_scenario():
    s = scenario_from_yaml(
        "release: {transfer_fraction: 0.35, retract_ramp_time: 0.7, object_weight: 2.5,"
        " weight_time_constant: 0.4}\n"
        "receiver: {orientation_tolerance: 0.2, close_timeout: 1.5, dwell_time: 0.05,"
        " grasp_confirm_time: 0.02, closed_width: 0.004, pull_delay: 0.2, pull_timeout: 2.0,"
        " pull_direction: [0, 0, 2], finger_closing_speed: 0.15}\n"
        "giver: {finger_opening_speed: 0.8}\n"
    )
    hd = build_handover(s)
    cue = hd.giver.joint_grasp.parameters
    assert (cue.region_radius, cue.dwell_time, cue.force_threshold, cue.vision_only_after) == (
        s.release.joint_grasp_distance, s.release.joint_grasp_dwell_time,
        s.release.joint_grasp_force, s.release.joint_grasp_vision_after)
    imp = hd.receiver.arm.impedance
    assert imp.K[0] == s.receiver.stiffness and imp.K_free[0] == s.receiver.free_stiffness
    release = hd.giver.release.parameters
    assert (release.transfer_fraction, release.retract_ramp_time, release.object_weight,
            release.weight_time_constant) == (0.35, 0.7, 2.5, 0.4)
    assert (release.release_threshold, release.debounce_time) == (0.5, 0.03)  # config's
    grasp = hd.receiver.grasp_logic.parameters
    assert (grasp.orientation_tolerance, grasp.close_timeout, grasp.dwell_time,
            grasp.grasp_confirm_time, grasp.closed_width, grasp.pull_delay,
            grasp.pull_timeout) == (0.2, 1.5, 0.05, 0.02, 0.004, 0.2, 2.0)
    assert grasp.pull_unit == pytest.approx([0, 0, 1])
    assert (grasp.pull_speed, grasp.pull_distance) == (0.05, 0.08)  # config's
    assert hd.receiver.gripper._speeds == (0.1, 0.15)
    assert hd.giver.gripper._speeds == (0.8, 0.2)


def test_a_human_receiver_has_its_own_controller_subdiagram():
    hd = build_handover(load_scenario("replay_human"))
    top = {s.get_name() for s in hd.diagram.GetSystems()}
    assert {"station", "giver_controller", "receiver_hand_controller"} <= top
    inside = {s.get_name() for s in hd.receiver.diagram.GetSystems()}
    assert {"receiver_replayed_hand", "receiver_hand_mount_reference",
            "receiver_grasp_logic"} <= inside and "receiver_diff_ik" not in inside
    assert hd.station.diagram.GetInputPort("receiver.desired_state").size() == 12


def test_the_receiver_impedance_runs_no_python_at_the_plant_rate(monkeypatch):
    """Between linearisations the plant's receiver torques come from C++ systems: in 50 ms
    of a handover (50 plant steps, 5 linearisations) the impedance's Python actuation is
    never called and its affine law a handful of times, and the plant receives the same
    torques as the controller's own Python output gives."""
    from handover_drake.systems.impedance import CartesianImpedanceController

    calls = {"affine_law": 0, "actuation": 0}
    affine, actuation = (CartesianImpedanceController._calc_affine_law,
                         CartesianImpedanceController._calc_actuation_linear)

    def counted_affine(self, context, output):
        calls["affine_law"] += 1
        affine(self, context, output)

    def counted_actuation(self, context, output):
        calls["actuation"] += 1
        actuation(self, context, output)

    monkeypatch.setattr(CartesianImpedanceController, "_calc_affine_law", counted_affine)
    monkeypatch.setattr(CartesianImpedanceController, "_calc_actuation_linear",
                        counted_actuation)
    hd = build_handover(load_scenario("moving"))
    simulator = Simulator(hd.diagram)
    root = simulator.get_mutable_context()
    set_initial_state(hd.station, hd.station.plant.GetMyMutableContextFromRoot(root),
                         hd.giver.q0, hd.receiver.q0, hd.scenario.giver.grip_below_centre,
                         hd.scenario.object_mass)
    simulator.AdvanceTo(0.05)
    assert calls["actuation"] == 0
    assert 1 <= calls["affine_law"] <= 10
    plant, arm = hd.station.plant, hd.station.receiver_arm
    applied = plant.get_actuation_input_port(arm).Eval(plant.GetMyContextFromRoot(root))
    imp = hd.receiver.arm.impedance
    python = imp.GetOutputPort("actuation").Eval(imp.GetMyContextFromRoot(root))
    np.testing.assert_allclose(applied, python, rtol=1e-12, atol=1e-9)
    assert np.abs(python).max() > 1.0  # real torques (gravity at least), not zeros
