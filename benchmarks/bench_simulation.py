"""Benchmark: the controllers' overhead and the real-time factor, measured inside one process.

Every simulator below is built once per repeat and advanced in turn, ``--slice`` seconds of
simulated time each (default 50 ms), in a freshly shuffled order every round, until each has
simulated the handover's duration; the CPU time (``time.process_time``) of every slice is
summed per simulator. The machine's load then hits all of them alike, and the ratios of one
repeat are same-run ratios. Printed: medians and interquartile ranges over ``--repeats``.

- ``handover``: the full diagram of the scenario (default: moving) at 1 ms.
- ``baseline``: the same plant and contact (both arms, grippers, the object held in the
  giver's grip) with every joint reference held constant, no Python systems, at 1 ms (the
  torque-controlled receiver arm held by a C++ joint PD plus its gravity torque).
- ``replayed`` (the physics floor): the same plant driven open loop by the handover's
  logged joint and finger references (C++ trajectory sources; the receiver arm through
  the same C++ joint PD), at 1 ms: the cost of the moving arms and changing contacts
  without the Python controllers.
- ``handover_default``: the full diagram at the scenario's own plant step, when that is not
  1 ms (otherwise ``handover`` serves).
- ``handover_sensing_Xms``: the full diagram at 1 ms with the wrist sensing (load estimate,
  joint-grasp cue, release logic) every X ms instead of the scenario's
  ``sensing_period`` (``--sensing-period``, default 2 ms): the cost of that rate.
- ``handover_step_Xms``: the full diagram at a plant step of X ms (``--plant-step``,
  default 2 ms; README "Rates": not the default): its real-time factor; and
  ``replayed_step_Xms``, the physics floor at that step.
- ``handover_live_ports`` (or ``handover_sampled_ports``): the full diagram at 1 ms with
  the plant's output ports the other way than the scenario has them: computed from the
  plant's current state (``use_sampled_output_ports: false``; README "Rates": not the
  default) or sampled at its last step (``true``, Drake's default and the scenarios'; the
  plant's step is then an unrestricted update).
- ``handover_impedance_Xms``: the full diagram at 1 ms with the receiver's Cartesian
  impedance linearised every X ms instead of every ``impedance_period``
  (``--impedance-period``, default 0: the exact law at every plant step).

Then one more run of the handover, with every Python system's callbacks (output
calculations and updates) timed exclusively (time in a callback minus the time of the
callbacks it evaluates): the per-system in-simulation cost, in percent of the CPU time of a
baseline advanced in turn with it. A callback's time includes the plant computations its
port evaluations trigger (e.g. the body poses or reaction forces it is the first to read).

Last, ``--sweep-episodes`` randomised fault-free episodes of a sweep, one after the other:
episodes per CPU second (diagram build, simulation and outcome included).

``--json FILE`` writes ``overhead_1ms`` (handover / baseline at 1 ms), ``rtf_default``
(simulated / CPU seconds of the handover at the default step), ``physics_floor_1ms``
(replayed / baseline), each with its median and IQR under ``figures``, the per-system
costs, ``sweep_episodes_per_cpu_s`` and the run's settings. The physics floor also bounds
the goals: ``rtf_floor_1ms`` (replayed's real-time factor) is the real-time factor the
handover would have if its controllers cost nothing, and ``sweep_bound_episodes_per_cpu_s``
the sweep throughput then (the sweep's figure divided by the replay's share of the
handover's CPU time, an estimate: it assumes the sweep's episodes are like the handover).

    python benchmarks/bench_simulation.py [--repeats 3] [--slice 0.05] [--json FILE]
"""

from __future__ import annotations

import argparse
import collections
import copy
import functools
import random
import sys
import time

import numpy as np


def _handover_simulator(scenario, model=None):
    """A ready simulator of the full handover diagram (as ``simulate`` sets it up)."""
    from pydrake.systems.analysis import Simulator

    from handover_drake.scenario.builder import build_handover
    from handover_drake.scenario.station import set_initial_state

    hd = build_handover(scenario, model)
    simulator = Simulator(hd.diagram)
    root = simulator.get_mutable_context()
    set_initial_state(hd.station, hd.station.plant.GetMyMutableContextFromRoot(root),
                      hd.giver.q0, hd.receiver.q0, scenario.giver.grip_below_centre,
                      scenario.object_mass)
    simulator.Initialize()
    return simulator


def _baseline_simulator(scenario):
    """The same plant with every joint reference held constant (no Python systems)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from handover_drake.scenario.station import add_plant, set_initial_state

    builder = DiagramBuilder()
    station = add_plant(builder, scenario)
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
        if instance == station.receiver_arm:
            _hold_receiver_arm(builder, station, src.get_output_port(), qr)
    simulator = Simulator(builder.Build())
    pc = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    set_initial_state(station, pc, qg, qr, scenario.giver.grip_below_centre,
                         scenario.object_mass)
    simulator.Initialize()
    return simulator


#: Joint PD gains of the C++ controller holding a torque-controlled receiver arm in the
#: baseline and the replay (those of the giver's plant-internal PD, models/lwr4.urdf).
RECEIVER_HOLD_KP = np.array([3000.0, 3000.0, 2000.0, 2000.0, 1000.0, 600.0, 600.0])
RECEIVER_HOLD_KD = np.array([150.0, 150.0, 90.0, 90.0, 40.0, 25.0, 25.0])


def _hold_receiver_arm(builder, station, desired_port, q_gravity):
    """A torque-controlled receiver arm (no plant-internal PD) held on ``desired_port`` by
    C++ systems only: a joint PD (``PidController``) plus the constant gravity torque of
    the arm and its gripper at ``q_gravity``, in place of its Python impedance controller."""
    if not station.receiver_is_arm or station.plant.num_actuated_dofs(station.receiver_arm) == 0:
        return
    from pydrake.systems.controllers import PidController
    from pydrake.systems.primitives import Adder, ConstantVectorSource

    from handover_drake.scenario.frames import FLANGE_TO_GRASP
    from handover_drake.systems.impedance import control_model

    plant = station.plant
    model, _ = control_model(station.X_W_receiver_base, FLANGE_TO_GRASP,
                             station.finger_positions(False))
    ctx = model.CreateDefaultContext()
    model.SetPositions(ctx, model.gripper_instance, model.finger_positions)
    model.SetPositions(ctx, model.arm_instance, np.asarray(q_gravity, float)[:7])
    tau_g = -model.CalcGravityGeneralizedForces(ctx)[:7]
    pd = builder.AddSystem(PidController(RECEIVER_HOLD_KP, np.zeros(7), RECEIVER_HOLD_KD))
    gravity = builder.AddSystem(ConstantVectorSource(tau_g))
    total = builder.AddSystem(Adder(2, 7))
    builder.Connect(plant.get_state_output_port(station.receiver_arm),
                    pd.get_input_port_estimated_state())
    builder.Connect(desired_port, pd.get_input_port_desired_state())
    builder.Connect(pd.get_output_port_control(), total.get_input_port(0))
    builder.Connect(gravity.get_output_port(), total.get_input_port(1))
    builder.Connect(total.get_output_port(), plant.get_actuation_input_port(station.receiver_arm))


def _replayed_simulator(scenario, logs):
    """The plant driven by the logged references (first-order hold, C++ sources only)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from handover_drake.scenario.station import add_plant, set_initial_state

    builder = DiagramBuilder()
    station = add_plant(builder, scenario)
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
        if instance == station.receiver_arm:
            _hold_receiver_arm(builder, station, src.get_output_port(), x[0, :n])
    simulator = Simulator(builder.Build())
    pc = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    n_r = plant.num_positions(station.receiver_arm)
    set_initial_state(station, pc, logs["giver_reference"][0, :7],
                         logs["receiver_reference"][0, :n_r], scenario.giver.grip_below_centre,
                         scenario.object_mass)
    simulator.Initialize()
    return simulator


def run_interleaved(factories: dict, duration: float, slice_s: float, rng) -> dict:
    """CPU seconds per simulator to simulate ``duration``, advanced ``slice_s`` at a time in
    a shuffled order each round (simulators built by ``factories``, not timed)."""
    return advance_interleaved({name: make() for name, make in factories.items()}, duration,
                               slice_s, rng)


def advance_interleaved(sims: dict, duration: float, slice_s: float, rng) -> dict:
    """CPU seconds each of the built simulators ``sims`` takes to reach ``duration``,
    advanced ``slice_s`` at a time in a shuffled order each round."""
    cpu = dict.fromkeys(sims, 0.0)
    t = 0.0
    names = list(sims)
    while t < duration - 1e-9:
        t = min(duration, t + slice_s)
        rng.shuffle(names)
        for name in names:
            c0 = time.process_time()
            sims[name].AdvanceTo(t)
            cpu[name] += time.process_time() - c0
    return cpu


class CallbackTimer:
    """Exclusive CPU time of every Python system's callbacks, by system name.

    While active, the ``LeafSystem.Declare...`` methods that take a callback wrap it; a
    callback's time excludes that of the callbacks it evaluates through its input ports.
    Build the diagram inside ``with CallbackTimer() as timer:``.
    """

    WRAPPED = ("DeclareVectorOutputPort", "DeclareAbstractOutputPort",
               "DeclarePeriodicDiscreteUpdateEvent", "DeclarePeriodicUnrestrictedUpdateEvent",
               "DeclarePeriodicPublishEvent", "DeclareInitializationDiscreteUpdateEvent")

    def __init__(self):
        self.exclusive = collections.defaultdict(float)
        self.calls = collections.Counter()
        self._stack: list[float] = []  # time spent in children of each open callback
        self._saved = {}
        self._names: dict[int, str] = {}

    def _name(self, system) -> str:
        """``parent/name`` of a system (``giver_diff_ik/solver``, ``station/poses``)."""
        key = id(system)
        if key not in self._names:
            parts = system.GetSystemPathname().split("::")
            self._names[key] = "/".join(parts[-2:])
        return self._names[key]

    def _wrap(self, system, callback):
        timer = self

        @functools.wraps(callback)
        def timed(*args):
            timer._stack.append(0.0)
            c0 = time.process_time()
            try:
                return callback(*args)
            finally:
                spent = time.process_time() - c0
                children = timer._stack.pop()
                name = timer._name(system)
                timer.exclusive[name] += spent - children
                timer.calls[name] += 1
                if timer._stack:
                    timer._stack[-1] += spent

        return timed

    def __enter__(self):
        from pydrake.systems.framework import LeafSystem

        for method in self.WRAPPED:
            original = getattr(LeafSystem, method)
            self._saved[method] = original

            def patched(system, *args, _original=original, **kwargs):
                args = [self._wrap(system, a) if callable(a) and not isinstance(a, type)
                        else a for a in args]
                kwargs = {k: (self._wrap(system, v) if k in ("calc", "update", "publish")
                              and callable(v) else v) for k, v in kwargs.items()}
                return _original(system, *args, **kwargs)

            setattr(LeafSystem, method, patched)
        return self

    def __exit__(self, *exc):
        from pydrake.systems.framework import LeafSystem

        for method, original in self._saved.items():
            setattr(LeafSystem, method, original)


def per_system_cost(scenario, duration: float, slice_s: float, rng) -> dict:
    """Exclusive CPU time of each Python system over one handover of ``duration``, in % of
    the CPU time of a baseline advanced in turn with it (``slice_s`` slices, shuffled)."""
    with CallbackTimer() as timer:
        handover = _handover_simulator(scenario)
    baseline = _baseline_simulator(scenario)
    timer.exclusive.clear()
    timer.calls.clear()
    cpu = advance_interleaved({"handover": handover, "baseline": baseline}, duration, slice_s,
                              rng)
    base = cpu["baseline"]
    rows = {name: {"percent_of_baseline": 100.0 * c / base,
                   "us_per_call": 1e6 * c / max(timer.calls[name], 1),
                   "calls": timer.calls[name]}
            for name, c in sorted(timer.exclusive.items(), key=lambda kv: -kv[1])}
    python = sum(timer.exclusive.values())
    return {"systems": rows, "python_percent_of_baseline": 100.0 * python / base,
            "rest_percent_of_baseline": 100.0 * (cpu["handover"] - python) / base,
            "instrumented_overhead": cpu["handover"] / base}


def sweep_throughput(scenario, episodes: int, seed: int) -> dict:
    """Episodes per CPU second of randomised fault-free sweep episodes (build, simulation,
    outcome: :func:`simulate_episode` as a sweep runs it), one after the other in this
    process; a sweep with ``jobs`` processes on ``jobs`` free cores runs ``jobs`` times as
    many per second."""
    from handover_drake.apps.sweep import Randomization, episode_inputs, simulate_episode

    randomize = Randomization(faults=("none",))
    cpu, outcomes = [], []
    for i in range(episodes):
        inputs = episode_inputs(randomize, seed, i)
        c0 = time.process_time()
        row = simulate_episode(scenario, inputs)
        cpu.append(time.process_time() - c0)
        outcomes.append(row["outcome"])
    return {"episodes": episodes, "cpu_s": cpu, "outcomes": outcomes,
            "episodes_per_cpu_s": episodes / sum(cpu) if cpu else None}


def _stats(values) -> dict:
    a = np.asarray(values, float)
    q1, med, q3 = np.percentile(a, [25, 50, 75])
    return {"median": float(med), "iqr": float(q3 - q1), "values": a.tolist()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--slice", type=float, default=0.05, help="simulated s per turn")
    parser.add_argument("--scenario", default="moving")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    parser.add_argument("--sensing-period", type=float, nargs="*", default=[0.002],
                        help="also run the handover at these wrist-sensing periods (s)")
    parser.add_argument("--plant-step", type=float, nargs="*", default=[0.002],
                        help="also run the handover at these plant steps (s)")
    parser.add_argument("--impedance-period", type=float, nargs="*", default=[0.0],
                        help="also run the handover with the receiver's impedance linearised "
                             "at these periods (s; 0: the exact law every plant step)")
    parser.add_argument("--sweep-episodes", type=int, default=4,
                        help="randomised episodes of the sweep throughput (0: skip it)")
    args = parser.parse_args(argv)

    from handover_drake.ds.gmr import one_blas_thread
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.simulate import simulate

    scenario = load_scenario(args.scenario)
    if scenario.receiver.behaviour not in ("arm_ds", "fixed_site"):
        parser.error("the benchmark needs a scenario whose receiver is an arm "
                     f"(arm_ds or fixed_site); {args.scenario} has {scenario.receiver.behaviour}")
    default_step = float(scenario.plant.time_step)
    at_1ms = copy.deepcopy(scenario)
    at_1ms.plant.time_step = 1e-3
    rng = random.Random(args.seed)
    with one_blas_thread():
        reference = simulate(at_1ms)  # untimed: duration, outcome and logs to replay
        duration = float(reference.timing["simulated_s"])
        factories = {
            "handover": lambda: _handover_simulator(at_1ms),
            "baseline": lambda: _baseline_simulator(at_1ms),
            "replayed": lambda: _replayed_simulator(at_1ms, reference.logs),
        }
        if abs(default_step - 1e-3) > 1e-12:
            factories["handover_default"] = lambda: _handover_simulator(scenario)
        for period in args.sensing_period:  # the same handover at other wrist-sensing rates
            other = copy.deepcopy(at_1ms)
            other.sensing_period = period
            factories[f"handover_sensing_{period * 1e3:g}ms"] = (
                lambda other=other: _handover_simulator(other))
        for step in args.plant_step:  # the same handover and its replay at other plant steps
            if abs(step - 1e-3) < 1e-12:
                continue
            other = copy.deepcopy(at_1ms)
            other.plant.time_step = step
            if abs(step - default_step) > 1e-12:
                factories[f"handover_step_{step * 1e3:g}ms"] = (
                    lambda other=other: _handover_simulator(other))
            factories[f"replayed_step_{step * 1e3:g}ms"] = (
                lambda other=other: _replayed_simulator(other, reference.logs))
        for period in args.impedance_period:
            other = copy.deepcopy(at_1ms)
            other.impedance_period = period
            label = f"{period * 1e3:g}ms" if period > 0 else "exact"
            factories[f"handover_impedance_{label}"] = (
                lambda other=other: _handover_simulator(other))
        # The plant's output ports the other way (sampled at its last step, or live).
        other = copy.deepcopy(at_1ms)
        other.plant.use_sampled_output_ports = not scenario.plant.use_sampled_output_ports
        ports = "sampled" if other.plant.use_sampled_output_ports else "live"
        factories[f"handover_{ports}_ports"] = lambda other=other: _handover_simulator(other)
        runs = [run_interleaved(factories, duration, args.slice, rng)
                for _ in range(args.repeats)]
        systems = per_system_cost(at_1ms, duration, args.slice, rng)
        sweep = (sweep_throughput(scenario, args.sweep_episodes, args.seed)
                 if args.sweep_episodes > 0 else None)
    default_key = "handover_default" if "handover_default" in factories else "handover"
    figures = {
        "overhead_1ms": _stats([r["handover"] / r["baseline"] for r in runs]),
        "floor_1ms": _stats([r["replayed"] / r["baseline"] for r in runs]),
        "rtf_default": _stats([duration / r[default_key] for r in runs]),
        "rtf_baseline_1ms": _stats([duration / r["baseline"] for r in runs]),
        # Upper bounds of the goals with controllers that cost nothing: the replayed
        # references' real-time factor, and the sweep scaled by the replay's CPU share.
        "rtf_floor_by_plant_step": {"1ms": _stats([duration / r["replayed"] for r in runs]),
                                    **{name.removeprefix("replayed_step_"):
                                       _stats([duration / r[name] for r in runs])
                                       for name in factories
                                       if name.startswith("replayed_step_")}},
        "replayed_share_1ms": _stats([r["replayed"] / r["handover"] for r in runs]),
        "cpu_s": {name: _stats([r[name] for r in runs]) for name in factories},
        "overhead_1ms_by_sensing_period": {
            name.removeprefix("handover_sensing_"): _stats([r[name] / r["baseline"] for r in runs])
            for name in factories if name.startswith("handover_sensing_")},
        "rtf_by_plant_step": {
            name.removeprefix("handover_step_"): _stats([duration / r[name] for r in runs])
            for name in factories if name.startswith("handover_step_")},
        "overhead_1ms_by_impedance_period": {
            name.removeprefix("handover_impedance_"): _stats([r[name] / r["baseline"]
                                                              for r in runs])
            for name in factories if name.startswith("handover_impedance_")},
        f"overhead_1ms_{ports}_ports": _stats([r[f"handover_{ports}_ports"] / r["baseline"]
                                               for r in runs]),
    }
    print(f"handover simulation benchmark: scenario {scenario.name}, {duration:.2f} s simulated "
          f"({'succeeded' if reference.success else 'FAILED'}, release "
          f"{reference.events['release']:.3f} s), default step {default_step * 1e3:g} ms, "
          f"{args.repeats} repeats interleaved in {args.slice * 1e3:g} ms slices; "
          "median [IQR] of CPU time")
    for name in factories:
        s = figures["cpu_s"][name]
        print(f"  {name:<24} CPU {s['median']:7.2f} s [{s['iqr']:.2f}]   real-time factor "
              f"{duration / s['median']:5.2f}")
    for key, label in (("overhead_1ms", "overhead_1ms (handover / baseline)"),
                       ("floor_1ms", "physics floor (replayed / baseline)"),
                       ("rtf_default", "rtf_default (handover at the default step)")):
        s = figures[key]
        print(f"{label:<46}{s['median']:6.3f}  [IQR {s['iqr']:.3f}]")
    for step, st in figures["rtf_floor_by_plant_step"].items():
        print(f"{'physics floor real-time factor, ' + step + ' step':<46}{st['median']:6.3f}  "
              f"[IQR {st['iqr']:.3f}]  (the bound of rtf with free controllers)")
    for step, st in figures["rtf_by_plant_step"].items():
        print(f"{'real-time factor at a ' + step + ' plant step':<46}{st['median']:6.3f}  "
              f"[IQR {st['iqr']:.3f}]")
    for key, label in (("overhead_1ms_by_sensing_period", "overhead_1ms at {} wrist sensing"),
                       ("overhead_1ms_by_impedance_period", "overhead_1ms, impedance {}")):
        for period, st in figures[key].items():
            print(f"{label.format(period):<46}{st['median']:6.3f}  [IQR {st['iqr']:.3f}]")
    st = figures[f"overhead_1ms_{ports}_ports"]
    print(f"{'overhead_1ms, plant outputs ' + ports:<46}{st['median']:6.3f}  "
          f"[IQR {st['iqr']:.3f}]")
    print("per-system in-simulation cost (exclusive CPU of the callbacks, % of the baseline):")
    for name, row in systems["systems"].items():
        print(f"  {name:<34}{row['percent_of_baseline']:7.2f} %  {row['us_per_call']:7.1f} µs"
              f" x {row['calls']}")
    print(f"  {'all Python callbacks':<34}{systems['python_percent_of_baseline']:7.2f} %;"
          f" the rest (plant, C++ systems, framework): "
          f"{systems['rest_percent_of_baseline']:.1f} % (instrumented overhead "
          f"{systems['instrumented_overhead']:.2f})")
    sweep_bound = None
    if sweep is not None:
        sweep_bound = sweep["episodes_per_cpu_s"] / figures["replayed_share_1ms"]["median"]
        print(f"sweep throughput: {sweep['episodes_per_cpu_s']:.3f} episodes per CPU second "
              f"({sweep['episodes']} randomised episodes, {', '.join(sweep['outcomes'])}); "
              f"with free controllers about {sweep_bound:.3f} (the sweep over the replay's "
              "share of the handover's CPU)")
    if args.json:
        from handover_drake.fileio import write_json

        write_json(args.json, {
            "scenario": scenario.name, "simulated_s": duration, "repeats": args.repeats,
            "slice_s": args.slice, "default_time_step": default_step,
            "release_s": reference.events["release"], "success": bool(reference.success),
            "overhead_1ms": figures["overhead_1ms"]["median"],
            "rtf_default": figures["rtf_default"]["median"],
            "physics_floor_1ms": figures["floor_1ms"]["median"],
            "sweep_episodes_per_cpu_s": sweep["episodes_per_cpu_s"] if sweep else None,
            "rtf_floor_1ms": figures["rtf_floor_by_plant_step"]["1ms"]["median"],
            "sweep_bound_episodes_per_cpu_s": sweep_bound,
            "figures": figures, "per_system": systems, "sweep": sweep,
            "python": sys.version.split()[0],
        })
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
