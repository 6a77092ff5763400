"""The arms stand on pedestals at a table: models/pedestal.sdf, models/table.sdf, welded to
the world by ``station.add_pedestals_and_table``; the arms keep their base poses, and a
dropped object lands on the table."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from handover_drake import geometry as geo
from handover_drake.scenario import station
from handover_drake.scenario.config import load_scenario
from handover_drake.scenario.frames import pose_from_config
from handover_drake.scenario.objects import OBJECTS
from handover_drake.scenario.station import PEDESTAL_HEIGHT, add_plant

#: Height of the table top's upper face above the floor (models/table.sdf), m.
TABLE_TOP = 0.45


def _station(name):
    s = load_scenario(name)
    builder = DiagramBuilder()
    return s, add_plant(builder, s)


def _pose(plant, frame):
    return frame.CalcPoseInWorld(plant.CreateDefaultContext())


def test_pedestals_stand_under_the_arm_bases_and_the_table_between_them():
    s, station = _station("moving")
    plant = station.plant
    for who, arm, cfg in (("giver", station.giver_arm, s.giver),
                          ("receiver", station.receiver_arm, s.receiver)):
        X_base = _pose(plant, plant.GetFrameByName("base", arm))
        expected = pose_from_config(cfg.base_xyz, cfg.base_rpy_deg)
        assert X_base.IsNearlyEqualTo(expected, 1e-12)  # the arm did not move
        ped = plant.GetModelInstanceByName(f"{who}::pedestal")
        body = plant.GetBodyByName("pedestal", ped)
        assert plant.IsAnchored(body)
        X_top = _pose(plant, body.body_frame())
        assert X_top.translation() == pytest.approx(X_base.translation())
        assert X_top.translation()[2] == pytest.approx(PEDESTAL_HEIGHT)
    table = plant.GetBodyByName("table", plant.GetModelInstanceByName("table"))
    assert plant.IsAnchored(table)
    X_table = _pose(plant, table.body_frame())
    mid = (np.asarray(s.giver.base_xyz) + np.asarray(s.receiver.base_xyz)) / 2
    assert X_table.translation() == pytest.approx([mid[0], mid[1], 0.0])
    # the table's long side (x) points from the giver to the receiver
    d = np.asarray(s.receiver.base_xyz) - np.asarray(s.giver.base_xyz)
    assert X_table.rotation().matrix()[:, 0] == pytest.approx(
        np.append(d[:2] / np.linalg.norm(d[:2]), 0.0), abs=1e-12)


def test_furniture_adds_no_degrees_of_freedom_and_the_exchange_passes_above_the_table():
    s, station = _station("moving")
    plant = station.plant
    # 7 + 7 arm joints, 2 + 2 fingers, 7 for the free object: nothing else moves
    assert plant.num_positions() == 25
    site = np.asarray(s.exchange_site.xyz)
    half_length = OBJECTS[s.object].half_length
    assert site[2] - half_length - 0.1 > TABLE_TOP  # a held object clears the table


def test_a_floating_receiver_hand_has_no_pedestal():
    _, station = _station("replay_human")
    plant = station.plant
    assert plant.HasModelInstanceNamed("giver::pedestal")
    assert not plant.HasModelInstanceNamed("receiver::pedestal")
    assert plant.HasModelInstanceNamed("table")


def test_a_dropped_object_comes_to_rest_on_the_table_top():
    """7 kg against two pads pressing ~35 N each: the object slips out of the giver's grip
    at the start and falls; the table's collision geometry catches it (without it, it
    would fall to the floor, 0.45 m lower)."""
    from handover_drake.scenario.simulate import simulate

    s = load_scenario("moving")
    s.object_mass = 7.0
    result = simulate(s, duration=2.0)
    assert result.outcome["dropped"]
    pose = result.logs["object_pose"][-1]
    radius, half_length = OBJECTS[s.object].half_width, OBJECTS[s.object].half_length
    axis = geo.quaternion_to_rotation_matrix(pose[3:][None])[0][:, 2]  # the cylinder's axis
    c = abs(axis[2])
    lowest = pose[2] - (c * half_length + np.sqrt(max(1.0 - c * c, 0.0)) * radius)
    assert lowest == pytest.approx(TABLE_TOP, abs=0.006)
    assert abs(result.logs["object_pose"][-1, 2] - result.logs["object_pose"][-20, 2]) < 0.01


@pytest.mark.slow
@pytest.mark.parametrize("name", ["moving", "mixed", "fixed", "light_cuboid",
                                  "heavy_cylinder", "replay_human", "pose_changes",
                                  "unreliable_receiver"])
def test_no_preset_run_touches_the_furniture(name, monkeypatch):
    """Every preset's run is the same with and without the pedestals and the table: nothing
    in them comes near the furniture. Two different plants (other bodies, other geometry
    indices) sum their contact problems in other orders, so "the same" is within the golden
    logs' tolerances (tests/golden/regenerate.py): paths within a micrometre, loads within a
    millinewton, events within one plant step, the same outcome."""
    from handover_drake.scenario.simulate import simulate

    with_furniture = simulate(name)
    monkeypatch.setattr(station, "add_pedestals_and_table", lambda *a, **k: {})
    without = simulate(name)
    for key in ("giver_pose", "receiver_pose", "object_pose"):
        np.testing.assert_allclose(with_furniture.logs[key], without.logs[key], rtol=0,
                                   atol=1e-6, err_msg=key)
    for key in ("giver_load", "receiver_load"):
        np.testing.assert_allclose(with_furniture.logs[key], without.logs[key], rtol=0,
                                   atol=1e-3, err_msg=key)
    step = with_furniture.scenario.plant.time_step
    assert with_furniture.events == pytest.approx(without.events, abs=step, nan_ok=True)
    assert with_furniture.outcome["success"] == without.outcome["success"]
    assert with_furniture.outcome.get("failure_reason") == without.outcome.get("failure_reason")
