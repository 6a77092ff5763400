"""Guards for impossible meetings: manipulability along recorded runs, the IK meeting check."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from handover_drake.errors import ScenarioError
from handover_drake.scenario import load_scenario
from handover_drake.scenario.dexterity import dexterity, dexterity_warnings, manipulability
from handover_drake.scenario.frames import pose_from_config
from handover_drake.scenario.preflight import check_hands_can_meet
from handover_drake.scenario.station import add_control_arm

DATA = Path(__file__).parent / "data"


def test_manipulability_is_the_product_of_the_singular_values(rng):
    J = rng.normal(size=(6, 7))
    assert manipulability(J) == pytest.approx(np.prod(np.linalg.svd(J)[1]), rel=1e-10)
    J[:, :2] = 0.0
    J[5] = 0.0  # rank 5: singular
    assert manipulability(J) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("name, base, singular", [("moving", [1.5, 0.0, 0.6], False),
                                                   ("bases_far", [1.85, 0.25, 0.6], True)])
def test_the_guard_flags_the_straightened_elbows_of_a_recorded_run(name, base, singular):
    with np.load(DATA / f"trace_{name}.npz") as d:
        t, qg, qr = d["t"].astype(float), d["giver_q"].astype(float), d["receiver_q"].astype(float)
    for q, X in ((qg, pose_from_config([0, 0, 0.6], [0, 0, 0])),
                 (qr, pose_from_config(base, [0, 0, 180]))):
        plant, frame = add_control_arm(X)
        w, margin = dexterity(plant, frame, q[::5])
        report = dexterity_warnings(t[::5], w, margin)
        assert report["near_singularity"] == singular
        assert not report["at_joint_limit"]
        if singular:
            i = np.argmin(w)
            assert abs(np.degrees(q[::5][i, 3])) < 5.0  # the elbow (a4) is straight


def test_bases_the_hands_can_reach_pass_and_bases_too_far_apart_are_rejected():
    s = load_scenario("moving")
    check_hands_can_meet(s)
    s.receiver.base_xyz = [1.85, 0.25, 0.6]  # reachable with bent elbows: not rejected
    check_hands_can_meet(s)
    s.receiver.base_xyz = [2.08, 0.0, 0.6]  # met only with elbows bent by 7-9°
    with pytest.raises(ScenarioError, match="elbows bent"):
        check_hands_can_meet(s)
    s.receiver.base_xyz = [3.0, 0.0, 0.6]
    with pytest.raises(ScenarioError, match="can never meet"):
        check_hands_can_meet(s)
    s = load_scenario("replay_human")  # a recorded hand goes where it is told
    s.receiver.base_xyz = [3.0, 0.0, 0.6]
    check_hands_can_meet(s)


def test_scenario_validation_rejects_bases_too_far_apart_before_simulating(tmp_path):
    from handover_drake.scenario import load_scenario as load

    path = tmp_path / "far.yaml"
    text = "target_case: moving\nreceiver: {behaviour: arm_ds, base_xyz: [%s, 0.6]}\n"
    path.write_text(text % "2.3, 0.0")
    with pytest.raises(ScenarioError, match="hands"):
        load(path)
    path.write_text(text % "1.7, 0.1")
    assert load(path).receiver.base_xyz == [1.7, 0.1, 0.6]
