"""Benchmark: real-time factor of the default handover and the controllers' overhead.

Same run, same machine:

- ``handover``: the moving-target preset on the shipped default model (the full diagram:
  DS sources, filters, differential IK, load estimators, release and receiver logic).
- ``baseline``: the same plant and contact (both arms, grippers, the bottle held in the
  giver's grip) with every joint reference held constant (no Python controllers at all),
  simulated for the same time.
- ``replayed``: for insight, the same plant driven open loop by the handover's logged joint
  and finger references (C++ trajectory sources, no Python systems): the cost of the
  moving arms and changing contacts alone, without the controllers.
- ``IK QPs``: for insight, Drake's differential-IK QP (``DoDifferentialInverseKinematics``,
  C++) solved alone for both arms once per logged control step, at the logged references
  and twists: the solver work any implementation of these controllers has to do.
  ``replayed + IK QPs`` over ``baseline`` is a lower bound of the overhead; what the
  target leaves below 1.5 is the budget for everything else (DS, filters, estimators,
  release and grasp logic), printed per controller update.

Prints medians over ``--repeats`` runs; targets at time step 1 ms: real-time factor ≥ 1.5,
overhead (handover wall time / baseline wall time) ≤ 1.5.

    python benchmarks/bench_simulation.py [--repeats 3] [--time-step 0.001]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def run_handover(scenario, model=None):
    from handover_drake.scenario.simulate import simulate

    result = simulate(scenario, model=model)
    return result.timing["simulated_s"], result.timing["wall_s"], result.success, result.logs


def run_baseline(scenario, duration: float) -> float:
    """Wall time (s) of the same plant with constant joint references for ``duration``."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from handover_drake.scenario import station as st

    builder = DiagramBuilder()
    station = st.add_plant(builder, scenario)
    plant = station.plant
    qg = np.radians(scenario.giver.q0_deg)
    qr = np.radians(scenario.receiver.q0_deg)
    targets = [
        (station.giver_arm, np.concatenate([qg, np.zeros(7)])),
        (station.receiver_arm, np.concatenate([qr, np.zeros(7)])),
        (station.giver_gripper, np.concatenate([station.finger_positions(True), np.zeros(2)])),
        (station.receiver_gripper,
         np.concatenate([station.finger_positions(False), np.zeros(2)])),
    ]
    for instance, x in targets:
        src = builder.AddSystem(ConstantVectorSource(x))
        builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(instance))
    simulator = Simulator(builder.Build())
    pc = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    st.set_initial_state(station, pc, qg, qr, scenario.giver.grip_below_centre)
    simulator.Initialize()
    t0 = time.perf_counter()
    simulator.AdvanceTo(duration)
    return time.perf_counter() - t0


def run_replayed(scenario, logs) -> float:
    """Wall time (s) of the plant driven by the logged references (first-order hold)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from handover_drake.scenario import station as st

    builder = DiagramBuilder()
    station = st.add_plant(builder, scenario)
    plant = station.plant
    t = logs["t"]
    for instance, key in (
        (station.giver_arm, "giver_reference"),
        (station.receiver_arm, "receiver_reference"),
        (station.giver_gripper, "giver_gripper_reference"),
        (station.receiver_gripper, "receiver_gripper_reference"),
    ):
        x = logs[key]
        n = x.shape[1] // 2
        traj = PiecewisePolynomial.FirstOrderHold(t, x[:, :n].T)
        src = builder.AddSystem(TrajectorySource(traj, output_derivative_order=1))
        builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(instance))
    simulator = Simulator(builder.Build())
    pc = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    st.set_initial_state(station, pc, logs["giver_reference"][0, :7],
                         logs["receiver_reference"][0, : plant.num_positions(
                             station.receiver_arm)], scenario.giver.grip_below_centre)
    simulator.Initialize()
    t0 = time.perf_counter()
    simulator.AdvanceTo(float(t[-1]))
    return time.perf_counter() - t0


def run_ik_qps(scenario, logs) -> tuple[float, int]:
    """Wall time (s) and count of the two arms' differential-IK QPs at the logged steps."""
    from pydrake.multibody.inverse_kinematics import DoDifferentialInverseKinematics

    from handover_drake.scenario import station as st
    from handover_drake.systems.conversions import twist_to_spatial_velocity
    from handover_drake.systems.ik import differential_ik_parameters

    work = []
    for arm, who in ((scenario.giver, "giver"), (scenario.receiver, "receiver")):
        plant, grasp = st.add_control_arm(st.pose_from_config(arm.base_xyz, arm.base_rpy_deg))
        q = logs[f"{who}_reference"][:, :7]
        V = logs[f"{who}_twist_command"]
        params = differential_ik_parameters(plant, scenario.control_period, q[0])
        work.append((plant, plant.CreateDefaultContext(), grasp, params, q, V))
    t0 = time.perf_counter()
    count = 0
    for plant, ctx, grasp, params, q, V in work:
        for qk, Vk in zip(q, V, strict=True):
            plant.SetPositions(ctx, qk)
            DoDifferentialInverseKinematics(
                plant, ctx, twist_to_spatial_velocity(Vk).get_coeffs(), grasp, params
            )
            count += 1
    return time.perf_counter() - t0, count


def count_controller_updates(scenario, duration: float) -> int:
    """Periodic updates of the Python systems other than the IK in ``duration`` seconds."""
    from handover_drake.scenario.builder import all_systems, build_handover
    from handover_drake.systems.ik import DifferentialIK

    count = 0
    for system in all_systems(build_handover(scenario).diagram):
        timing = system.GetUniquePeriodicDiscreteUpdateAttribute()
        if timing is None or isinstance(system, DifferentialIK):
            continue
        if type(system).__module__.startswith("handover_drake"):
            count += int(duration / timing.period_sec() + 1e-9) + 1
    return count


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--time-step", type=float, default=1e-3)
    parser.add_argument("--scenario", default="moving")
    args = parser.parse_args(argv)

    from handover_drake.scenario.config import load_scenario

    scenario = load_scenario(args.scenario)
    scenario.plant.time_step = args.time_step
    if scenario.receiver.behaviour not in ("arm_ds", "fixed_site"):
        parser.error("the benchmark needs a scenario whose receiver is an arm "
                     f"(arm_ds or fixed_site); {args.scenario} has {scenario.receiver.behaviour}")
    rows = []
    replayed = []
    qps = []
    for _ in range(args.repeats):
        sim_t, wall_h, ok, logs = run_handover(scenario)
        wall_b = run_baseline(scenario, sim_t)
        rows.append((sim_t, wall_h, wall_b, ok))
        replayed.append((float(logs["t"][-1]), run_replayed(scenario, logs)))
        qps.append(run_ik_qps(scenario, logs))
    sim_t = statistics.median(r[0] for r in rows)
    wall_h = statistics.median(r[1] for r in rows)
    wall_b = statistics.median(r[2] for r in rows)
    rtf_h = statistics.median(r[0] / r[1] for r in rows)
    rtf_b = statistics.median(r[0] / r[2] for r in rows)
    overhead = statistics.median(r[1] / r[2] for r in rows)
    print(f"handover simulation benchmark: scenario {scenario.name}, time step "
          f"{args.time_step * 1e3:g} ms, {args.repeats} repeats (medians)")
    print(f"{'run':<28}{'simulated s':>12}{'wall s':>10}{'real-time factor':>18}")
    print(f"{'handover (full diagram)':<28}{sim_t:>12.2f}{wall_h:>10.2f}{rtf_h:>18.2f}")
    print(f"{'baseline (constant refs)':<28}{sim_t:>12.2f}{wall_b:>10.2f}{rtf_b:>18.2f}")
    sim_r = statistics.median(r[0] for r in replayed)
    wall_r = statistics.median(r[1] for r in replayed)
    print(f"{'replayed refs (no Python)':<28}{sim_r:>12.2f}{wall_r:>10.2f}{sim_r / wall_r:>18.2f}")
    wall_qp = statistics.median(q[0] for q in qps)
    n_qp = qps[0][1]
    print(f"{'IK QPs alone (' + str(n_qp) + ' solves)':<28}{'':>12}{wall_qp:>10.3f}"
          f"{'':>18}")
    wall_r_at_sim_t = wall_r * sim_t / sim_r  # the replayed run's wall time for sim_t
    print(f"controllers' overhead (wall ratio handover / baseline): {overhead:.2f}; "
          f"handover / replayed refs: {wall_h / wall_r_at_sim_t:.2f}")
    floor = (wall_r_at_sim_t + wall_qp) / wall_b
    budget = (1.5 - floor) * wall_b
    updates = count_controller_updates(scenario, sim_t)
    print(f"lower bound of the overhead (replayed + IK QPs) / baseline: {floor:.2f}; the 1.5 "
          f"target leaves {budget * 1e3:.0f} ms for all other controller work, "
          f"{budget / updates * 1e6:.1f} µs for each of the other {updates} Python updates "
          "(filters, load estimators, release, grasp and gripper logic, with the DS "
          "evaluations and poses they read)")
    spent = wall_h - wall_r_at_sim_t - wall_qp
    print(f"those updates take {spent * 1e3:.0f} ms here: {spent / updates * 1e6:.0f} µs each")
    print(f"targets: real-time factor >= 1.5 -> {'met' if rtf_h >= 1.5 else 'NOT met'}; "
          f"overhead <= 1.5 -> {'met' if overhead <= 1.5 else 'NOT met'}; "
          f"handovers succeeded: {sum(r[3] for r in rows)}/{len(rows)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
