"""The settled monitor: a run ends once its outcome is physically settled (plant state and
contact results only), and not before."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from handover_drake.scenario.builder import build_handover
from handover_drake.scenario.config import load_scenario
from handover_drake.scenario.settle import SettledMonitor
from handover_drake.scenario.station import set_initial_state


def _simulator(place_object=None):
    s = load_scenario("moving")
    hd = build_handover(s)
    sim = Simulator(hd.diagram)
    root = sim.get_mutable_context()
    plant = hd.station.plant
    pc = plant.GetMyMutableContextFromRoot(root)
    set_initial_state(hd.station, pc, hd.giver.q0, hd.receiver.q0, s.giver.grip_below_centre,
                      s.object_mass)
    if place_object is not None:
        plant.SetFreeBodyPose(pc, hd.station.object_body, place_object)
    sim.Initialize()
    monitor = SettledMonitor(hd, root)
    sim.set_monitor(monitor)
    return sim, monitor, hd


def test_an_object_lying_free_on_the_floor_ends_the_run():
    # The object upright on the floor beside the giver, away from both arms: the giver's
    # grip is empty, its arm still approaches (the drop does not wait for the arms).
    sim, monitor, _ = _simulator(RigidTransform([0.3, -0.6, 0.115]))
    status = sim.AdvanceTo(1.5)
    assert monitor.reason == "dropped"
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    t_end = sim.get_context().get_time()
    assert t_end < 1.0  # it lands, 0.3 s later the run ends
    assert t_end - monitor.settled_at == pytest.approx(monitor.hold_time, abs=0.011)


def test_an_object_in_the_givers_grip_is_not_settled():
    sim, monitor, hd = _simulator()
    sim.AdvanceTo(0.5)  # at rest in the giver's grip at first, then the approach
    assert monitor.reason is None and math.isnan(monitor.settled_at)
    assert monitor.state() is None
    plant = hd.station.plant
    pc = plant.GetMyContextFromRoot(sim.get_context())
    assert np.abs(plant.GetVelocities(pc, hd.station.giver_arm)).max() > 0.05  # it moves
