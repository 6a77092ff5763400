"""The rival giver policies: each alone follows a fixed and a moving target through its
LeafSystem, the DMP reproduces its demonstration, policy state lives in the context, and a
scenario chooses the policy without any of them reading the receiver's controller."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from tolerances import assert_same_bits

from handover_drake import geometry as geo
from handover_drake.data.preprocessing import demonstration_state
from handover_drake.ds import PoseDS, load_model
from handover_drake.errors import DataError, HandoverError, ScenarioError
from handover_drake.policies import POLICY_NAMES, training_demonstrations
from handover_drake.policies.dmp import (
    DMPParameters,
    demonstration_in_target_frame,
    fit_dmp_policy,
    moving_part,
    representative_demonstration,
)
from handover_drake.policies.fitting import fitted_rival, with_settings
from handover_drake.policies.linear_ds import fit_linear_ds
from handover_drake.policies.min_jerk import (
    MinimumJerkPolicy,
    quintic_coefficients,
    quintic_values,
    right_jacobian,
)
from handover_drake.policies.poses import pose_from_frame, pose_in_frame
from handover_drake.policies.speed_law import SpeedLaw, fit_speed_law
from handover_drake.resources import default_model_path
from handover_drake.scenario.builder import build_handover
from handover_drake.scenario.config import load_scenario, scenario_from_yaml
from handover_drake.scenario.frames import hand_target_offset
from handover_drake.scenario.wiring import connections, cross_reads
from handover_drake.systems.giver_policies import AddGiverPolicy, PolicyVelocitySource

#: Why a context advanced alone and one advanced among others hold the same bits.
ALONE = "the same arithmetic on the same inputs in one process: the contexts share nothing"

DT = 0.01  # the scenarios' control period, s

#: A DS target like the station's exchange pose (hand frame rotated about all three axes).
TARGET = np.r_[0.7, 0.0, 0.8, geo.axis_angle_to_quaternion([1.2, 0.9, 1.2])]


def start_pose(side: float) -> np.ndarray:
    """A giver hand 0.52 m from TARGET on the ``side`` (sign of x̂) of its yz-plane, turned
    15° from it: inside the demonstrations' start region."""
    return pose_from_frame(np.r_[side * 0.25, -0.1, -0.45,
                                 geo.axis_angle_to_quaternion([0.15, -0.1, 0.2])], TARGET)


@pytest.fixture(scope="module")
def demos():
    return training_demonstrations()


@pytest.fixture(scope="module")
def shipped_pose_ds():
    return PoseDS(load_model(default_model_path()), mirroring="smooth")


class KinematicHand(LeafSystem):
    """A hand that moves exactly as commanded: its pose integrated from the twist input
    every ``dt`` (position by Euler, orientation by the exponential map)."""

    def __init__(self, x0, dt):
        super().__init__()
        self._dt = dt
        self._twist = self.DeclareVectorInputPort("twist", 6)
        self.DeclareDiscreteState(BasicVector(np.asarray(x0, float)))
        self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._step)
        self.DeclareVectorOutputPort(
            "pose", 7, lambda c, o: o.SetFromVector(c.get_discrete_state_vector().value()),
            prerequisites_of_calc={self.xd_ticket()})

    def _step(self, context, discrete_state):
        x = context.get_discrete_state_vector().value()
        p, q = geo.integrate_pose(x[:3], x[3:], self._twist.Eval(context), self._dt)
        discrete_state.get_mutable_vector().SetFromVector(np.r_[p, q])


class PoseOfTime(LeafSystem):
    """A target pose as a function of time."""

    def __init__(self, fn):
        super().__init__()
        self._fn = fn
        self.DeclareVectorOutputPort("pose", 7, lambda c, o: o.SetFromVector(fn(c.get_time())),
                                     prerequisites_of_calc={self.time_ticket()})


def closed_loop(policy, pose_ds, target_fn, hand0):
    """A kinematic hand driven by ``policy``'s LeafSystem toward ``target_fn(t)``:
    ``(initialised simulator, policy system, hand system)``."""
    builder = DiagramBuilder()
    source = AddGiverPolicy(builder, policy, pose_ds, DT)
    hand = builder.AddSystem(KinematicHand(hand0, DT))
    target = builder.AddSystem(PoseOfTime(target_fn))
    builder.Connect(hand.get_output_port(), source.GetInputPort("hand_pose"))
    builder.Connect(target.get_output_port(), source.GetInputPort("target_pose"))
    builder.Connect(source.GetOutputPort("twist"), hand.get_input_port())
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    return simulator, source, hand


def follow(policy, pose_ds, target_fn, hand0, duration):
    """Drive a kinematic hand with ``policy``'s LeafSystem toward ``target_fn(t)``; return
    the hand's and the target's final poses and the largest commanded speed."""
    simulator, source, hand = closed_loop(policy, pose_ds, target_fn, hand0)
    root = simulator.get_context()
    peak = 0.0
    for k in range(1, round(duration / 0.1) + 1):
        simulator.AdvanceTo(0.1 * k)
        V = source.GetOutputPort("twist").Eval(source.GetMyContextFromRoot(root))
        peak = max(peak, float(np.linalg.norm(V[:3])))
    x = hand.get_output_port().Eval(hand.GetMyContextFromRoot(root))
    return x, target_fn(duration), peak, source


def pose_gap(x, y):
    """(m, deg) between two poses."""
    return float(np.linalg.norm(x[:3] - y[:3])), float(np.degrees(geo.rotation_angle(x[3:],
                                                                                     y[3:])))


#: Per policy, (seconds, metres, degrees): within that time of the start the hand is that
#: close to a fixed target, and to a moving target that stopped 1.5 s after the start.
#: The linear DS converges slowest: its slowest mode decays at the certified margin ε.
FOLLOWS = {
    "pose_ds": (4.0, 0.005, 1.0),
    "dmp": (4.0, 0.005, 1.0),
    # the plan arrives at the predicted site; it re-plans once that is 5 mm off
    "min_jerk_predicted": (4.0, 0.005, 1.0),
    "linear_ds": (12.0, 0.01, 1.0),
}


@pytest.mark.parametrize("policy", POLICY_NAMES)
def test_each_policy_alone_reaches_a_fixed_target(policy, shipped_pose_ds):
    duration, tol, tol_deg = FOLLOWS[policy]
    x, target, peak, _ = follow(policy, shipped_pose_ds, lambda t: TARGET, start_pose(-1.0),
                                duration)
    gap, angle = pose_gap(x, target)
    assert gap <= tol and angle <= tol_deg, (gap, angle)
    assert 0.1 < peak < 2.0  # it moved, and did not run away


@pytest.mark.parametrize("policy", POLICY_NAMES)
def test_each_policy_alone_follows_a_moving_target(policy, shipped_pose_ds):
    """The target moves 0.19 m at 0.13 m/s (a receiver's hand coming closer) and stops; the
    hand starts on the mirrored side (x̂ > 0) of the target."""
    duration, tol, tol_deg = FOLLOWS[policy]
    u = np.array([0.0, 0.12, -0.05])

    def moving(t):
        return np.r_[TARGET[:3] + u * min(t, 1.5), TARGET[3:]]

    x, target, _, _ = follow(policy, shipped_pose_ds, moving, start_pose(1.0), duration)
    gap, angle = pose_gap(x, target)
    assert gap <= tol and angle <= tol_deg, (gap, angle)


def test_the_minimum_jerk_reach_meets_a_target_moving_all_the_way(shipped_pose_ds):
    """The prediction at work: a target moving at constant velocity throughout is met where
    it is at the plan's time of arrival (within 1 cm), not where it was."""
    u = np.array([0.0, 0.1, -0.04])

    def moving(t):
        return np.r_[TARGET[:3] + u * t, TARGET[3:]]

    simulator, source, hand = closed_loop("min_jerk_predicted", shipped_pose_ds, moving,
                                          start_pose(-1.0))
    root = simulator.get_context()
    simulator.AdvanceTo(1.0)
    arrival = source.model.arrival(source.policy_state(source.GetMyContextFromRoot(root)))
    simulator.AdvanceTo(arrival)
    x = hand.get_output_port().Eval(hand.GetMyContextFromRoot(root))
    gap = np.linalg.norm(x[:3] - moving(arrival)[:3])
    # where the target was at the start is far from where it is met
    assert np.linalg.norm(moving(arrival)[:3] - TARGET[:3]) > 0.15
    assert gap < 0.01, gap


# -- the DMP ------------------------------------------------------------------------------


def test_the_dmp_reproduces_its_demonstration(demos):
    """Run from its demonstration's start toward its fixed target, the DMP's reference
    follows the demonstration's motion within 12 mm and 3° (most of the gap at the start:
    the motion starts at a tenth of its peak speed, the DMP from rest) and ends within
    3 mm of its end."""
    policy = fit_dmp_policy(demos)
    index = representative_demonstration(demos)
    demo = moving_part(demos[index])
    target = np.r_[demo.target_p, demo.target_Q]
    x = policy.initial_state(np.r_[demo.p[0], demo.Q[0]], target)
    assert not policy.mirrored(x)  # the training demonstrations start at x̂ < 0
    t_demo = demo.t - demo.t[0]
    assert x[8] == pytest.approx(1.0, abs=1e-12)  # the law's rate at its own distance
    n = round(t_demo[-1] / DT)
    reference = []
    for _ in range(n + 1):
        reference.append(policy.reference(x)[0])
        x = policy.updated(x, None, target, 1.0, DT)
    reference = np.array(reference)
    t = DT * np.arange(n + 1)
    p = np.column_stack([np.interp(t, t_demo, demo.p[:, j]) for j in range(3)])
    err = np.linalg.norm(reference[:, :3] - p, axis=1)
    q = demo.Q[np.clip(np.searchsorted(t_demo, t), 0, len(t_demo) - 1)]
    angle = np.degrees(geo.rotation_angle(reference[:, 3:], q))
    assert err.max() < 0.012 and angle.max() < 3.0, (err.max(), angle.max())
    assert err[-1] < 0.003


def test_the_dmp_stepped_from_its_state_vector_is_the_librarys_dmp(demos):
    """Stepping from the state vector (a shallow copy of the fitted DMP per step) gives the
    library's own open-loop run toward the same goal (the target frame's origin), to
    1 µm: the same integrator over the same steps, rounding apart."""
    policy = fit_dmp_policy(demos)
    frame = np.r_[np.zeros(3), 1.0, 0.0, 0.0, 0.0]
    dmp = copy.deepcopy(policy._dmps[0])
    dmp.configure(goal_y=frame.copy())
    _, library = dmp.open_loop()
    _, Y = policy.demonstration
    x = policy.initial_state(Y[0], frame)  # the demonstration's own frame: its target
    ours = [x[17:24]]
    for _ in range(len(library) - 1):
        x = policy.updated(x, None, frame, 1.0, policy._dmps[0].dt_)
        ours.append(x[17:24])
    ours = np.array(ours)
    assert np.abs(ours[:, :3] - library[:, :3]).max() < 1e-6
    assert np.degrees(geo.rotation_angle(ours[:, 3:], library[:, 3:])).max() < 1e-4
    assert np.abs(Y[-1, :3]).max() < 0.01  # the demonstration ends at its target


def test_the_dmp_starting_on_the_other_side_imitates_the_mirrored_demonstration(demos):
    policy = fit_dmp_policy(demos)
    assert policy.mirrored(policy.initial_state(start_pose(1.0), TARGET))
    assert not policy.mirrored(policy.initial_state(start_pose(-1.0), TARGET))
    off = fit_dmp_policy(demos, mirroring="off")
    assert not off.mirrored(off.initial_state(start_pose(1.0), TARGET))


def test_a_dmp_needs_a_demonstration_toward_a_fixed_target(demos):
    moving = demos[0].select(slice(None))
    moving.target_p = np.tile(moving.target_p, (moving.n_samples, 1))
    with pytest.raises(DataError, match="fixed target"):
        demonstration_in_target_frame(moving)
    with pytest.raises(DataError, match="outside the 80 training"):
        fit_dmp_policy(demos, parameters=DMPParameters(demonstration=80))


# -- the minimum-jerk reach ---------------------------------------------------------------


def test_the_quintic_from_rest_is_the_minimum_jerk_profile():
    c = quintic_coefficients(np.zeros(3), np.zeros(3), np.zeros(3), np.array([0.3, -0.2, 0.1]),
                             2.0)
    for s in np.linspace(0.0, 2.0, 9):
        x, v, _ = quintic_values(c, s, 2.0)
        # exact arithmetic on both sides, rounding only: 1e-12 m
        assert x == pytest.approx(geo.minimum_jerk(s / 2.0) * np.array([0.3, -0.2, 0.1]),
                                  abs=1e-12)
        assert v == pytest.approx(geo.minimum_jerk_rate(s / 2.0) / 2.0
                                  * np.array([0.3, -0.2, 0.1]), abs=1e-12)


def test_a_quintic_meets_its_boundary_values():
    x0, v0, a0, xf = np.array([0.1]), np.array([0.4]), np.array([-1.5]), np.array([0.5])
    c = quintic_coefficients(x0, v0, a0, xf, 0.8)
    start, end = quintic_values(c, 0.0, 0.8), quintic_values(c, 0.8 - 1e-12, 0.8)
    assert np.allclose(np.r_[start], np.r_[x0, v0, a0], atol=1e-12)
    assert np.allclose(np.r_[end], np.r_[xf, 0.0, 0.0], atol=1e-9)  # 1e-12 s before the end
    with pytest.raises(HandoverError, match="positive duration"):
        quintic_coefficients(x0, v0, a0, xf, 0.0)


def test_the_right_jacobian_maps_rotation_vector_rates_to_body_rates():
    """ω_body of R(t) = exp([r(t)]×), by finite differences, equals J_r(r) ṙ to 1e-6 rad/s
    (central differences over 1e-6 s)."""
    r, r_dot, h = np.array([0.4, -0.7, 0.3]), np.array([0.2, 0.5, -0.3]), 1e-6
    q1 = geo.axis_angle_to_quaternion(r - h * r_dot)
    q2 = geo.axis_angle_to_quaternion(r + h * r_dot)
    body = geo.quaternion_to_axis_angle(geo.quaternion_product(geo.quaternion_inverse(q1), q2))
    assert body / (2 * h) == pytest.approx(right_jacobian(r) @ r_dot, abs=1e-6)


def test_a_re_plan_continues_the_reference_smoothly():
    """When the target jumps mid-reach the reference's pose, velocity and acceleration carry
    on (the re-plan starts from the plan's own state)."""
    law = SpeedLaw(1.3, 1.0)
    policy = MinimumJerkPolicy(law)
    x = policy.initial_state(start_pose(-1.0), TARGET)
    for _ in range(60):
        x = policy.updated(x, None, TARGET, 1.0, DT)
    before = policy.reference(x)
    jumped = np.r_[TARGET[:3] + np.array([0.0, 0.1, 0.0]), TARGET[3:]]
    x2 = policy.updated(x, None, jumped, 1.0, DT)
    assert np.linalg.norm(policy.site(x2)[:3] - policy.site(x)[:3]) > 0.05  # re-planned
    # the 10 m/s finite difference of the jump enters the estimate clipped to 1 m/s
    assert np.linalg.norm(x2[57:60]) <= (1.0 - math.exp(-DT / 0.1)) * 1.0 + 1e-12
    after = policy.reference(x2)
    # one 10 ms step at under 1 m/s and a bounded acceleration: under 1 cm and 0.05 m/s
    assert np.linalg.norm(after[0][:3] - before[0][:3]) < 0.01
    assert np.linalg.norm(after[1][:3] - before[1][:3]) < 0.05


# -- the speed law ------------------------------------------------------------------------


def _straight_reaches(law, distances, rate=100.0):
    from handover_drake.data.demonstration import Demonstration

    out = []
    for k, d in enumerate(distances):
        T = law[0] + law[1] * d
        t = np.arange(0.0, T + 0.5 / rate, 1.0 / rate)
        s = geo.minimum_jerk(t / T)[:, None]
        p = np.array([0.7, 0.0, 1.0]) + (1.0 - s) * np.array([-d, 0.0, 0.0])
        out.append(Demonstration(t=t, p=p, Q=np.tile([1.0, 0, 0, 0], (len(t), 1)),
                                 target_p=np.array([0.7, 0.0, 1.0]),
                                 target_Q=np.array([1.0, 0, 0, 0]), source=f"reach {k}"))
    return out


def test_the_speed_law_recovers_the_law_of_minimum_jerk_reaches():
    """Straight minimum-jerk reaches lasting 1.5 s + 1.1 s/m · d: the fit recovers both
    coefficients to 2 % (the peak speed is read after the 0.1 s moving average, which
    lowers a bell's peak by under 1 %)."""
    law = fit_speed_law(_straight_reaches((1.5, 1.1), [0.2, 0.35, 0.5, 0.7, 0.9]))
    assert law.intercept == pytest.approx(1.5, rel=0.02)
    assert law.slope == pytest.approx(1.1, rel=0.02)
    assert law.duration(0.5) == pytest.approx(2.05, rel=0.01)


def test_the_speed_law_refuses_data_that_cannot_give_one():
    with pytest.raises(DataError, match="at least 2"):
        fit_speed_law(_straight_reaches((1.5, 1.1), [0.3]))
    with pytest.raises(DataError, match="different distances"):
        fit_speed_law(_straight_reaches((1.5, 1.1), [0.4, 0.4, 0.4]))
    with pytest.raises(DataError, match="positive intercept"):
        SpeedLaw(-0.2, 1.0)


def test_the_default_demonstrations_give_a_law_near_their_generators(demos):
    """The default preset's demonstrations are generated with T = 1.58 s + 1.02 s/m · d,
    ±10 %; the fitted law predicts their durations over 0.4-0.8 m within 10 %."""
    law = fit_speed_law(demos)
    for d in (0.4, 0.6, 0.8):
        assert law.duration(d) == pytest.approx(1.58 + 1.02 * d, rel=0.1)


# -- the linear DS ------------------------------------------------------------------------


def test_the_linear_ds_is_one_certified_gain_fitted_like_the_default_model(demos):
    model = fit_linear_ds(demos)
    assert model.n_components == 1
    assert model.stability_margin() <= -0.1 * (1 - 1e-6)  # ε of the default preset
    xi = demonstration_state(demos[0])[:5]
    # V̂ = A ξ everywhere: a linear field, 1e-12 relative to its size
    assert model.predict(xi) == pytest.approx(xi @ model.gains[0].T, abs=1e-12)
    pds = fitted_rival("linear_ds", "hard", 0.7)
    assert (pds.mirroring_mode, pds.speed_scale) == ("hard", 0.7)


def test_a_memoised_rival_shares_its_fit_and_takes_its_own_settings():
    a, b = fitted_rival("dmp"), fitted_rival("dmp", "off", 0.7)
    assert b._dmps is a._dmps  # one fit
    assert (a.speed_scale, a.mirroring, b.speed_scale, b.mirroring) == (1.0, True, 0.7, False)
    slow = fitted_rival("min_jerk_predicted", speed_scale=0.5)
    # the speed law's duration over the speed scale, exactly (one division)
    assert slow.reach_duration(0.4) == 2.0 * fitted_rival("min_jerk_predicted").reach_duration(0.4)
    with pytest.raises(HandoverError, match="speed_scale must be a positive"):
        fitted_rival("dmp", speed_scale=0.0)
    with pytest.raises(HandoverError, match="not a fitted rival"):
        with_settings(object())
    with pytest.raises(HandoverError, match="not a rival policy"):
        fitted_rival("pose_ds")


# -- the LeafSystems ----------------------------------------------------------------------


@pytest.mark.parametrize("policy", ["dmp", "min_jerk_predicted"])
def test_two_contexts_of_one_policy_system_stay_independent(policy):
    """One system, two contexts driven toward different targets, stepped in turn: each ends
    exactly as it does alone (the policy's memory is in the context, not in the system)."""
    system = PolicyVelocitySource(fitted_rival(policy), DT)
    targets = (TARGET, np.r_[TARGET[:3] + np.array([0.1, -0.1, 0.05]), TARGET[3:]])

    def fresh(target):
        context = system.CreateDefaultContext()
        system.GetInputPort("hand_pose").FixValue(context, start_pose(-1.0))
        system.GetInputPort("target_pose").FixValue(context, target)
        return context

    def step(context):  # the system's periodic update, as a simulator would make it
        state = system.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(state.get_vector().value().copy())

    alone = []
    for target in targets:
        context = fresh(target)
        for _ in range(50):
            step(context)
        alone.append(system.policy_state(context))
    a, b = fresh(targets[0]), fresh(targets[1])
    for k in range(50):
        step(a)
        step(b)
        if k == 20:  # and a third context of the same system in between
            step(fresh(targets[1]))
    assert_same_bits(system.policy_state(a), alone[0], why=ALONE)
    assert_same_bits(system.policy_state(b), alone[1], why=ALONE)
    assert np.abs(alone[0] - alone[1]).max() > 1e-6  # the two targets make two runs


@pytest.mark.parametrize("policy", ["dmp", "min_jerk_predicted"])
def test_a_policy_system_has_the_ds_sources_ports_and_holds_at_zero_speed_scale(policy):
    system = PolicyVelocitySource(fitted_rival(policy), DT,
                                  target_offset=hand_target_offset(0.1, True))
    ins = {system.get_input_port(i).get_name() for i in range(system.num_input_ports())}
    outs = {system.get_output_port(i).get_name() for i in range(system.num_output_ports())}
    assert ins == {"hand_pose", "target_pose", "speed_scale"}
    assert {"twist", "xi", "target"} <= outs
    context = system.CreateDefaultContext()
    system.GetInputPort("hand_pose").FixValue(context, start_pose(-1.0))
    system.GetInputPort("target_pose").FixValue(context, TARGET)
    assert_same_bits(system.GetOutputPort("twist").Eval(context), np.zeros(6),
                     why="a policy that has not started commands exactly zero")
    for _ in range(30):
        state = system.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(state.get_vector().value().copy())
    assert np.linalg.norm(system.GetOutputPort("twist").Eval(context)[:3]) > 0.01
    system.GetInputPort("speed_scale").FixValue(context, [0.0])
    assert_same_bits(system.GetOutputPort("twist").Eval(context), np.zeros(6),
                     why="a zero speed scale makes the twist exactly zero")
    held = system.policy_state(context)
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    # the clock stops: nothing of the plan moves (the velocity estimate may, it is perception)
    assert_same_bits(state.get_vector().value()[1:11], held[:10],
                     why="the plan is held, copied, while the clock stops")
    # the target port composes the offset as the DS source does
    target = system.GetOutputPort("target").Eval(context)
    X = pose_in_frame(target, TARGET)
    assert X[:3] == pytest.approx(hand_target_offset(0.1, True).translation(), abs=1e-12)


def test_a_policy_system_refuses_a_model_without_the_interface():
    with pytest.raises(HandoverError, match="initial_state"):
        PolicyVelocitySource(object(), DT)
    with pytest.raises(HandoverError, match="period"):
        PolicyVelocitySource(fitted_rival("dmp"), 0.0)


def test_add_giver_policy_refuses_an_unknown_policy(shipped_pose_ds):
    with pytest.raises(ScenarioError, match=r"giver\.policy 'spline' unknown"):
        AddGiverPolicy(DiagramBuilder(), "spline", shipped_pose_ds, DT)


# -- the scenario -------------------------------------------------------------------------


def test_the_scenario_chooses_the_policy_and_refuses_an_unknown_one():
    assert scenario_from_yaml("target_case: moving\n").giver.policy == "pose_ds"
    assert scenario_from_yaml("giver: {policy: dmp}\n").giver.policy == "dmp"
    with pytest.raises(ScenarioError, match=r"giver.policy 'spline' unknown; use one of"):
        scenario_from_yaml("giver: {policy: spline}\n")


@pytest.mark.parametrize("policy", [p for p in POLICY_NAMES if p != "pose_ds"])
def test_no_rival_reads_the_receivers_controller(policy):
    """The wiring check of ``tests/test_sim_structure.py`` for each rival: the giver reads
    the station only, and its twist source is the chosen policy's."""
    scenario = load_scenario("moving")
    scenario.giver.policy = policy
    hd = build_handover(scenario)
    assert cross_reads(hd.diagram) == []
    giver = [c for c in connections(hd.diagram) if c[2] == ("giver_controller",)]
    assert giver and all(c[0] == ("station",) for c in giver)
    source = hd.giver.ds
    inside = hd.giver.diagram.GetSubsystemByName("giver_ds")
    assert source is inside
    if policy == "linear_ds":
        assert source.pose_ds.model.n_components == 1
    else:
        assert isinstance(source, PolicyVelocitySource) and source.pose_ds is None
    assert math.isclose(source.target_offset.translation()[1], -scenario.grasp_separation)
