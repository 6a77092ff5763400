"""Scenario files: presets, typed YAML loading and the errors a user can cause."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from handover_drake.errors import ScenarioError
from handover_drake.scenario.config import (
    Scenario,
    load_scenario,
    preset_names,
    scenario_from_yaml,
    scenario_to_yaml,
    validate,
)
from handover_drake.scenario.frames import grasp_offset, pose_from_config
from handover_drake.scenario.receiver_controller import replay_poses

PRESETS = {
    "moving", "mixed", "fixed", "light_cuboid", "heavy_cylinder", "replay_human",
    "pose_changes", "unreliable_receiver",
}


def test_all_presets_ship_and_load():
    assert PRESETS <= set(preset_names())
    for name in PRESETS:
        s = load_scenario(name)
        assert s.name == name
        assert s.description


def _object_in_drake(name: str):
    """Mass (kg) and collision shape of a shipped object model, as Drake's parser loads it."""
    from importlib.resources import files

    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    plant, scene_graph = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    (instance,) = Parser(plant).AddModels(str(files("handover_drake.models") / f"{name}.sdf"))
    plant.Finalize()
    (body,) = [plant.get_body(i) for i in plant.GetBodyIndices(instance)]
    (geometry,) = plant.GetCollisionGeometriesForBody(body)
    return body.default_mass(), scene_graph.model_inspector().GetShape(geometry)


def test_table2_cases_start_alike_and_share_the_exchange_site():
    cases = {n: load_scenario(n) for n in ("moving", "mixed", "fixed")}
    # Section 6: "In all cases, the initial configurations of the giver's and receiver's
    # arms was the same."
    for s in cases.values():
        assert s.giver.q0_deg == cases["moving"].giver.q0_deg
        assert s.receiver.q0_deg == cases["moving"].receiver.q0_deg
        assert s.object == cases["moving"].object
    # Cases 2 and 3 share the receiver: it reaches the site the same way in both
    assert cases["mixed"].receiver == cases["fixed"].receiver
    # Cases 2 and 3 go to one site (that it is where case 1 met is checked on the
    # simulation, test_sim_end_to_end.py).
    assert cases["mixed"].exchange_site == cases["fixed"].exchange_site


def test_figure12_variations_are_the_papers_objects_and_speeds():
    """Section 6, figures 12-14: "The giver's velocity was scaled by 1.2 in all cases ...
    a cuboid object of 0.1 kg with the receiver's velocity scaled by 0.7 ... a cylindrical
    object of 1 kg where the receiver is much slower (its velocity is scaled by 0.5)"; the
    Table 2 object is "a cylindrical object of mass 0.3 kg, height 22 cm and radius 4.4 cm"."""
    from pydrake.geometry import Box, Cylinder

    base = load_scenario("moving")
    mass, shape = _object_in_drake(base.object)
    assert mass == pytest.approx(0.3)
    assert isinstance(shape, Cylinder)
    assert (shape.radius(), shape.length()) == pytest.approx((0.044, 0.22))
    light, heavy = load_scenario("light_cuboid"), load_scenario("heavy_cylinder")
    for s, kg, receiver_scale in ((light, 0.1, 0.7), (heavy, 1.0, 0.5)):
        assert s.target_case == base.target_case == "moving"
        assert s.giver.speed_scale == pytest.approx(1.2 * base.giver.speed_scale)
        assert s.receiver.speed_scale == pytest.approx(receiver_scale * base.receiver.speed_scale)
        assert _object_in_drake(s.object)[0] == pytest.approx(kg)
        assert s.object_mass == 0.0  # the model's own mass is simulated
    assert isinstance(_object_in_drake(light.object)[1], Box)
    heavy_shape = _object_in_drake(heavy.object)[1]
    assert (heavy_shape.radius(), heavy_shape.length()) == pytest.approx((0.044, 0.22))


def test_yaml_round_trip(tmp_path):
    s = load_scenario("heavy_cylinder")
    path = tmp_path / "mine.yaml"
    path.write_text(scenario_to_yaml(s))
    s.plant.time_step = 2e-3  # the embedded MultibodyPlantConfig round-trips too
    s.release.transfer_fraction = 0.3
    path.write_text(scenario_to_yaml(s))
    back = load_scenario(path)
    plain = {k: v for k, v in dataclasses.asdict(back).items() if k != "plant"}
    assert plain == {k: v for k, v in dataclasses.asdict(s).items() if k != "plant"}
    assert repr(back.plant) == repr(s.plant) and back.plant.time_step == 2e-3


@pytest.mark.parametrize(
    "text, message",
    [
        ("target_cas: moving", "unknown key 'target_cas'; did you mean 'target_case'"),
        ("duration: soon", "duration must be a number; got 'soon'"),
        ("release: {timeuot: 2}", "line 1: unknown key 'release.timeuot'; did you mean "
                                  "'timeout'"),
        ("faults: {load_sensor: {noise: 1}}", "unknown key 'faults.load_sensor.noise'"),
        ("giver: {base_xyz: 0.5}", r"giver.base_xyz must be a list \(\[...\]\)"),
        ("receiver: {scripted_poses: [{xyz: [1, 2, 3], rpy: [0, 0, 0]}]}",
         r"unknown key 'receiver.scripted_poses\[0\].rpy'; did you mean 'rpy_deg'"),
        ("receiver: {pulls: maybe}", "pulls"),
        ("target_case: sideways", "target_case 'sideways' unknown"),
        ("receiver: {behaviour: telepathic}", "behaviour 'telepathic' unknown"),
        ("target_case: mixed", "fixed_site"),
        ("receiver: {behaviour: fixed_site}", "case 'mixed' or 'fixed'"),
        ("object: teapot", "object 'teapot' unknown"),
        ("giver: {q0_deg: [0, 0, 0]}", "giver.q0_deg must be a list of 7"),
        ("giver: {q0_deg: [0, 130, 0, 0, 0, 0, 0]}", r"outside the LWR4\+ joint limit"),
        ("plant: {time_step: 0.01}", "too coarse"),
        ("plant: {time_step: -0.001}", "positive"),
        ("time_step: 0.002", r"moved into the plant's settings.*plant: \{time_step"),
        ("control_period: 0.0001", "at least the plant time_step"),
        ("impedance_period: 0.0005", r"impedance_period 0.0005 s must be 0 \(the exact law"),
        ("impedance_period: -1", "impedance_period"),
        ("plant: {contact_model: magic}", "contact_model 'magic' unknown"),
        ("contact_model: point", "plant: {contact_model"),
        ("release: {transfer_fraction: 1.5}", "transfer_fraction"),
        ("release: {loosen_time: 0.5}", r"loosen_time 0.5 s must not exceed release.stop_time"),
        ("release: {loosen_time: -0.1}", "release.loosen_time must be zero or positive"),
        ("release: {regrip_fraction: 0}", r"regrip_fraction 0.0 must lie in \(0, 1\]"),
        ("release: {min_hold_force: -1}", "release.min_hold_force must be zero or positive"),
        ("receiver: {pull_direction: [0, 0, 0]}", "pull_direction"),
        ("receiver: {behaviour: scripted}", "scripted_poses"),
        ("receiver: {replay_rotation_scale: 2.0}", "replay_rotation_scale"),
        ("max_hand_speed: 0", "max_hand_speed"),
        ("max_joint_acceleration: -20", "max_joint_acceleration must be zero or positive"),
        ("target_case: mixed\nreceiver: {behaviour: fixed_site, site_reach: teleport}",
         "site_reach 'teleport' unknown"),
        ("receiver: {site_reach: minimum_jerk}", "behaviour 'arm_ds' has no site to reach"),
        ("target_case: fixed\nreceiver: {behaviour: fixed_site, site_reach_duration: -1}",
         "site_reach_duration must be zero or positive"),
        ("object_mass: -0.3", r"object_mass must be a mass in kg.*got -0.3"),
        ("object_mass: 50", r"7.0 \(the LWR4\+ payload\)"),
        ("target_case: fixed\nreceiver: {behaviour: fixed_site}\n"
         "exchange_site: {xyz: [0.75, 2.0, 0.8]}",
         r"is 2.\d\d m from the giver's shoulder, beyond the LWR4\+ reach of 1.03 m"),
        ("target_case: mixed\nreceiver: {behaviour: fixed_site, base_xyz: [3.0, 0, 0.6]}",
         r"from the receiver's shoulder, beyond the LWR4\+ reach"),
        ("- 1", "the scenario must be a mapping \\(key: value, ...\\); got a list"),
        ("", "empty"),
    ],
)
def test_bad_scenarios_raise_clear_errors(text, message):
    with pytest.raises(ScenarioError, match=message):
        scenario_from_yaml(text)


def test_unknown_preset_and_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="no scenario preset named 'nope'"):
        load_scenario("nope")
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "absent.yaml")


def test_validate_catches_edits_to_a_dataclass():
    s = Scenario()
    s.receiver.speed_scale = 0.0
    with pytest.raises(ScenarioError, match=r"receiver\.speed_scale"):
        validate(s)


def test_grasp_offset_is_symmetric_and_faces_the_hands():
    X = grasp_offset(0.1)
    assert (X @ X).GetAsMatrix4() == pytest.approx(np.eye(4), abs=1e-12)  # its own inverse
    R = X.rotation().matrix()
    assert R[:, 2] == pytest.approx([0, 0, -1])  # approach axes opposed
    assert R[:, 1] == pytest.approx([0, 1, 0])


def test_hand_frames_follow_the_paper_and_match_the_grasp_offset():
    """The DS sees hands in the paper's frame H (section 3, Fig. 1): z out of the palm,
    y up; the targets in H are the grasp-frame offset seen from the hand frames."""
    from handover_drake.scenario.frames import (
        GIVER_HAND_IN_GRASP,
        RECEIVER_HAND_IN_GRASP,
        hand_target_offset,
    )

    # Grasp frames (columns x, y, z) of a giver approaching along world +x with its grasp x
    # up, and of a receiver approaching along world -x with its grasp x down.
    giver_R_WG = np.array([[0, 0, 1], [0, -1, 0], [1, 0, 0]], float)
    receiver_R_WG = np.array([[0, 0, -1], [0, -1, 0], [-1, 0, 0]], float)
    pairs = ((giver_R_WG, GIVER_HAND_IN_GRASP), (receiver_R_WG, RECEIVER_HAND_IN_GRASP))
    for R_WG, C in pairs:
        R_WH = R_WG @ C.rotation().matrix()
        assert R_WH[:, 1] == pytest.approx([0, 0, 1])  # y up
        assert R_WH[:, 2] == pytest.approx(R_WG[:, 2])  # z = approach, out of the palm
    for giver, C_T, C_D in (
        (True, RECEIVER_HAND_IN_GRASP, GIVER_HAND_IN_GRASP),
        (False, GIVER_HAND_IN_GRASP, RECEIVER_HAND_IN_GRASP),
    ):
        X = C_T.inverse() @ grasp_offset(0.1) @ C_D
        assert X.GetAsMatrix4() == pytest.approx(
            hand_target_offset(0.1, giver).GetAsMatrix4(), abs=1e-12
        )
    # The giver's target lies below the receiver's hand, the receiver's above the giver's.
    assert hand_target_offset(0.1, True).translation()[1] == pytest.approx(-0.1)
    assert hand_target_offset(0.1, False).translation()[1] == pytest.approx(0.1)


def test_replayed_receiver_lands_at_the_exchange_site():
    X = pose_from_config([0.7, 0.0, 0.9], [90.0, 90.0, -90.0])
    t, p, Q = replay_poses(None, X, [1.5, 0.0, 0.0], start_frame=100)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert p[-1] == pytest.approx(X.translation())
    assert np.abs(np.linalg.norm(Q, axis=1) - 1).max() < 1e-9
    from handover_drake.geometry import quaternion_to_rotation_matrix

    assert quaternion_to_rotation_matrix(Q[-1]) == pytest.approx(X.rotation().matrix(), abs=1e-9)
    # The person reaches toward the giver (at the origin): the hand ends nearer to it.
    assert np.linalg.norm(p[0, :2]) > np.linalg.norm(p[-1, :2])
    with pytest.raises(ScenarioError, match="replay_start_frame"):
        replay_poses(None, X, [1.5, 0.0, 0.0], start_frame=10_000)


def test_object_mass_override_changes_the_wrist_load():
    """The giver's wrist reads the object's weight: 0.3 kg from the model, 0.6 kg overridden."""
    from handover_drake.scenario.simulate import simulate

    loads = {}
    for mass in (0.0, 0.6):
        s = load_scenario("moving")
        s.object_mass = mass
        # both hands nearly still: the wrist reads the weight, not the reach's inertia
        s.giver.speed_scale = s.receiver.speed_scale = 0.05
        logs = simulate(s, duration=0.4).logs
        loads[mass] = float(np.median(logs["giver_load"][logs["t"] > 0.2]))
    assert loads[0.0] == pytest.approx(0.3 * 9.81, rel=0.05)
    assert loads[0.6] == pytest.approx(0.6 * 9.81, rel=0.05)


def test_an_object_too_heavy_for_the_grip_slips_out_and_counts_as_dropped():
    """7 kg against two pads pressing ~35 N each: the object slides out of the giver's
    grip and falls; the outcome must say so (held by neither hand, not in either grip)."""
    from handover_drake.scenario.simulate import simulate

    s = load_scenario("moving")
    s.object_mass = 7.0
    result = simulate(s, duration=1.0)
    o = result.outcome
    assert o["dropped"] and not o["released"] and not o["success"]
    assert not o["object_in_giver_grip"] and not o["object_in_receiver_grip"]
    # it falls onto the table (top 0.45 m up, about 0.15 m below the grip) and lies there
    assert result.logs["object_pose"][-1, 2] < result.logs["object_pose"][0, 2] - 0.1


def test_scenario_with_its_plant_config_pickles_for_sweep_workers():
    import pickle

    s = load_scenario("fixed")
    s.plant.time_step = 2e-3
    back = pickle.loads(pickle.dumps(s))
    assert repr(back.plant) == repr(s.plant) and back.plant.time_step == 2e-3
