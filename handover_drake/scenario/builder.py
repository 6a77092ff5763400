"""The full handover diagram of a scenario (sections 5-7 wired around the station's plant).

Giver (the robot)::

    giver_hand_pose, receiver_hand_pose (or giver_exchange_site) -> giver_ds
        -> giver_velocity_filter -> giver_diff_ik -> plant (giver arm desired state)
    plant reaction forces -> giver_wrist_load -> release_logic -> giver_gripper_command
    release_logic + receiver_grasp_logic -> giver_coordinator
        -> giver_ds.speed_scale (halt at the joint grasp), giver_diff_ik.retract (retreat)

Receiver, ``arm_ds`` / ``fixed_site``: a second arm driven by the same DS toward the giver's
hand (or ``receiver_exchange_site``): receiver_ds -> receiver_velocity_filter ->
receiver_grasp_logic (closes once the giver's hand is within reach, then pulls up) ->
receiver_diff_ik -> plant. ``replay`` / ``scripted``: a floating hand whose mount follows a
recorded human hand (``receiver_replayed_hand``) or a hand that changes its pose three
times (``receiver_scripted_hand``), plus the grasp logic's pull. ``receiver_finger_sensor``
-> receiver_grasp_logic -> receiver_gripper_command; receiver_grasp_logic.joint_grasp ->
release_logic. Faults of ``scenario.faults`` are spliced in by
:func:`handover_drake.scenario.faults.add_faults`.

Every system is named; :func:`build_handover` returns the diagram and the handles that
:func:`~handover_drake.scenario.simulate.simulate` logs.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from handover_drake.errors import ModelError, ScenarioError
from handover_drake.scenario import station as st
from handover_drake.scenario.faults import add_faults, receiver_pull_settings
from handover_drake.systems import (
    AddDSVelocitySource,
    AddFingerSensor,
    AddFramePoseSource,
    AddGripperCommand,
    AddHandTarget,
    AddReceiverGraspLogic,
    AddReleaseLogic,
    AddVelocityFilter,
    AddWristLoadEstimator,
    FixedSiteTarget,
    ReplayedHandTarget,
    ScriptedTarget,
)
from handover_drake.systems.ik import AddDifferentialIK

#: Sample period of the logs, s.
LOG_PERIOD = 0.01
#: Frame of the shipped KTH sample at which the taker's grip force passes 1 N (the
#: recorded grasp); the replay runs up to it and then holds, waiting for the robot.
KTH_GRASP_FRAME = 374


def grasp_offset(separation: float) -> RigidTransform:
    """X_GrGg: the giver's grasp frame in the receiver's grasp frame at the exchange.

    The receiver's grasp frame rotated 180° about its y axis (the hands face each other)
    and shifted by ``separation`` along its x (the giver grips the lower part, the
    receiver the upper one; the giver's grasp x points up, the receiver's down, so the
    same transform also gives the receiver's grasp frame in the giver's).
    """
    return RigidTransform(RotationMatrix.MakeYRotation(np.pi), [separation, 0.0, 0.0])


def hand_target_offset(separation: float, giver: bool) -> RigidTransform:
    """X_TD: a DS target D in the other hand's frame T, both in the paper's hand frame H.

    Section 3: the giver's target is the receiver's hand frame rotated 180° about its y
    axis, with a constant offset toward the object's free part: ``separation`` below the
    receiver's hand (the giver grips the lower part). The receiver's target in the
    giver's hand frame is the same rotation, ``separation`` above it. This is
    :func:`grasp_offset` expressed in the hand frames H of ``station``.
    """
    dy = -separation if giver else separation
    return RigidTransform(RotationMatrix.MakeYRotation(np.pi), [0.0, dy, 0.0])


class GiverCoordinator(LeafSystem):
    """Combines the release logic's commands with what the giver sees of the receiver.

    - ``speed_scale`` = the release logic's ``motion_scale`` times the receiver's: once the
      receiver has reached the giver's hand and closes its fingers (seen by the giver, the
      paper's visual cue), the giver halts and lets the receiver lead the load transfer
      (section 5).
    - ``retract`` = the release logic's ``retract``, except while the giver still grips an
      object that the receiver holds too (a timed-out transfer): it then keeps still rather
      than tear the object out of the receiver's hand.

    Input ports:
        motion_scale (1), retract (1), grip (1): from the release logic.
        receiver_motion_scale (1): the receiver's grasp logic (1 approaching, 0 closing).
        joint_grasp (1): 1 while the receiver's fingers hold the object.

    Output ports:
        speed_scale (1): in [0, 1], for the giver's DS.
        retract (1): 1 = go back to the initial configuration, for the giver's IK.
    """

    def __init__(self):
        super().__init__()
        self._inputs = {
            name: self.DeclareVectorInputPort(name, 1)
            for name in ("motion_scale", "retract", "grip", "receiver_motion_scale", "joint_grasp")
        }
        self.DeclareVectorOutputPort("speed_scale", 1, self._calc_speed)
        self.DeclareVectorOutputPort("retract", 1, self._calc_retract)

    def _value(self, context, name) -> float:
        return float(self._inputs[name].Eval(context)[0])

    def _calc_speed(self, context, output):
        m = self._value(context, "motion_scale") * self._value(context, "receiver_motion_scale")
        output.SetAtIndex(0, min(max(m, 0.0), 1.0))

    def _calc_retract(self, context, output):
        both_hold = self._value(context, "grip") >= 0.5 and (
            self._value(context, "joint_grasp") >= 0.5
        )
        retract = self._value(context, "retract") >= 0.5 and not both_hold
        output.SetAtIndex(0, 1.0 if retract else 0.0)


@dataclasses.dataclass
class HandoverDiagram:
    """The built diagram and the systems whose outputs and states make up the result."""

    diagram: object
    station: st.Station
    scenario: object
    giver_q0: np.ndarray
    receiver_q0: np.ndarray
    systems: dict
    loggers: dict


def load_pose_ds(model, scenario, speed_scale: float):
    """A PoseDS of a model path or object (default: the shipped default model)."""
    from handover_drake.ds import GMRDynamicalSystem, PoseDS, load_model
    from handover_drake.resources import default_model_path

    if model is None:
        path = default_model_path()
        if not Path(path).is_file():
            raise ModelError(
                f"the shipped default model {path} is missing; train one with "
                "`handover-drake train --preset default` or pass --model PATH"
            )
        model = load_model(path)
    elif not isinstance(model, GMRDynamicalSystem):
        model = load_model(model)
    return PoseDS(model, mirroring=scenario.mirroring, speed_scale=speed_scale)


def replay_poses(
    path: str | Path | None,
    X_W_exchange: RigidTransform,
    giver_direction,
    start_frame: int = 0,
    rotation_scale: float = 1.0,
):
    """The recorded taker's right hand placed in the world: ``(t, p (N, 3), Q (N, 4))``.

    The recording is cut to ``[start_frame, KTH_GRASP_FRAME]`` (its grasp) and placed by a yaw
    rotation (its giver-to-taker direction along ``giver_direction``'s horizontal part) and
    a translation (its grasp position at ``X_W_exchange``). The hand's orientation is the
    exchange orientation of ``X_W_exchange`` composed with the recorded rotation relative
    to the grasp frame (scaled by ``rotation_scale`` in angle), so the person's wrist turns
    are replayed on a robot-hand convention.
    """
    from handover_drake import geometry as geo
    from handover_drake.resources import resource_path

    path = resource_path("kth_sample_hands.npz") if not path else Path(path)
    if not Path(path).is_file():
        raise ScenarioError(
            f"the recorded receiver {path} is missing; give receiver.replay_file "
            "(an npz with t, taker_p, taker_Q, giver_p)"
        )
    with np.load(path) as data:
        try:
            t, p, Q, pg = (np.array(data[k], float) for k in ("t", "taker_p", "taker_Q", "giver_p"))
        except KeyError as exc:
            raise ScenarioError(f"{path} lacks the array {exc}; it has {data.files}") from None
    k = min(KTH_GRASP_FRAME, t.size - 1)
    if not 0 <= start_frame < k - 1:
        raise ScenarioError(
            f"receiver.replay_start_frame {start_frame} must lie in [0, {k - 2}] (the recorded "
            f"grasp is frame {k})"
        )
    sl = slice(start_frame, k + 1)
    t, p, Q, pg = t[sl], p[sl], Q[sl], pg[sl]
    Q = geo.make_sign_continuous(geo.as_unit_quaternions(Q, "taker_Q", tol=1e-3, normalize=True))
    d_rec = p[0] - pg[0]
    d_world = np.asarray(giver_direction, float)
    yaw = np.arctan2(d_world[1], d_world[0]) - np.arctan2(d_rec[1], d_rec[0])
    R_yaw = RotationMatrix.MakeZRotation(yaw).matrix()
    p_w = (p - p[-1]) @ R_yaw.T + X_W_exchange.translation()
    R_rec = geo.quaternion_to_rotation_matrix(Q)
    R_rel = np.einsum("ji,njk->nik", R_rec[-1], R_rec)  # R_rec(t_ex)ᵀ R_rec(t)
    if rotation_scale != 1.0:
        rotvec = geo.quaternion_to_axis_angle(geo.rotation_matrix_to_quaternion(R_rel))
        R_rel = geo.quaternion_to_rotation_matrix(
            geo.axis_angle_to_quaternion(rotation_scale * rotvec)
        )
    R_w = np.einsum("ij,njk->nik", X_W_exchange.rotation().matrix(), R_rel)
    return t - t[0], p_w, geo.rotation_matrix_to_quaternion(R_w)


def _add_arm_ik(builder, s, plant, arm, control_plant, control_grasp, q0, twist_port, who):
    """Differential IK of one arm: ``twist_port`` in, the arm's desired state to the plant."""
    ik = AddDifferentialIK(
        builder, control_plant, control_grasp, s.control_period, q0, name=f"{who}_diff_ik",
        max_hand_speed=s.max_hand_speed, max_hand_rotation_speed=s.max_hand_rotation_speed,
    )
    builder.Connect(twist_port, ik.GetInputPort("twist_command"))
    builder.Connect(ik.GetOutputPort("state_desired"), plant.get_desired_state_input_port(arm))
    return ik


def build_handover(scenario, model=None, meshcat=None) -> HandoverDiagram:
    """Build the diagram of ``scenario`` with the pose DS ``model`` (path, model or None)."""
    s = scenario
    dt, ts = s.control_period, s.sensing_period
    builder = DiagramBuilder()
    station = st.add_station(builder, s)
    plant = station.plant
    giver_pose_ds = load_pose_ds(model, s, s.giver.speed_scale)
    receiver_pose_ds = load_pose_ds(giver_pose_ds.model, s, s.receiver.speed_scale)
    giver_offset = hand_target_offset(s.grasp_separation, giver=True)
    receiver_offset = hand_target_offset(s.grasp_separation, giver=False)
    # The exchange site is the giver's hand pose (frame H) there.
    X_W_site_hand = st.pose_from_config(s.exchange_site.xyz, s.exchange_site.rpy_deg)
    systems: dict = {}

    # Hands (in the paper's hand frame H, section 3) and the object as poses.
    giver_hand = AddFramePoseSource(
        builder, plant, station.giver_grasp, "giver_hand_pose", st.GIVER_HAND_IN_GRASP
    )
    receiver_hand = AddFramePoseSource(
        builder, plant, station.receiver_grasp, "receiver_hand_pose", st.RECEIVER_HAND_IN_GRASP
    )
    object_pose = AddFramePoseSource(
        builder, plant, station.object_body.body_frame(), "object_pose"
    )

    # Giver: DS -> filter -> differential IK -> arm.
    giver_q0 = np.radians(s.giver.q0_deg)
    control_plant, control_grasp = st.add_control_arm(station.X_W_giver_base)
    # Moving and mixed cases: the DS target is the receiver's hand composed with the grasp
    # offset; fixed case: the exchange site itself (the giver's grasp pose there).
    giver_ds = AddDSVelocitySource(
        builder, giver_pose_ds, None if s.target_case == "fixed" else giver_offset,
        name="giver_ds",
    )
    builder.Connect(giver_hand.get_output_port(), giver_ds.GetInputPort("hand_pose"))
    if s.target_case == "fixed":
        site = AddHandTarget(builder, FixedSiteTarget(X_W_site_hand), "giver_exchange_site")
        builder.Connect(site.GetOutputPort("pose"), giver_ds.GetInputPort("target_pose"))
    giver_filter = AddVelocityFilter(
        builder, dt, s.velocity_filter_time_constant, "giver_velocity_filter"
    )
    builder.Connect(giver_ds.GetOutputPort("twist"), giver_filter.GetInputPort("twist_desired"))
    giver_ik = _add_arm_ik(builder, s, plant, station.giver_arm, control_plant, control_grasp,
                           giver_q0, giver_filter.GetOutputPort("twist_command"), "giver")
    giver_load = AddWristLoadEstimator(
        builder, plant, station.giver_weld, station.gripper_mass, s.release.load_time_constant,
        ts, plant.GetBodyByName("palm", station.giver_gripper), name="giver_wrist_load",
    )
    receiver_load = AddWristLoadEstimator(
        builder, plant, station.receiver_weld, station.gripper_mass,
        s.release.load_time_constant, LOG_PERIOD,
        plant.GetBodyByName("palm", station.receiver_gripper),
        name="receiver_wrist_load",
    )
    release = AddReleaseLogic(
        builder, giver_load, ts, name="release_logic",
        release_threshold=s.release.zero_crossing_threshold,
        debounce_time=s.release.debounce_time,
        transfer_timeout=s.release.timeout,
        deceleration_time=s.release.stop_time,
    )
    gate = builder.AddSystem(GiverCoordinator())
    gate.set_name("giver_coordinator")
    for name in ("motion_scale", "retract", "grip"):
        builder.Connect(release.GetOutputPort(name), gate.GetInputPort(name))
    builder.Connect(gate.GetOutputPort("speed_scale"), giver_ds.GetInputPort("speed_scale"))
    builder.Connect(gate.GetOutputPort("retract"), giver_ik.GetInputPort("retract"))
    giver_gripper = AddGripperCommand(
        builder, plant, station.giver_gripper,
        station.finger_positions(False), station.finger_positions(True),
        name="giver_gripper_command", closing_speed=0.2, opening_speed=1.0, time_step=dt,
        initially_closed=True,
    )
    builder.Connect(release.GetOutputPort("grip"), giver_gripper.GetInputPort("grip"))

    # Receiver.
    receiver_ds_source = AddDSVelocitySource(
        builder, receiver_pose_ds, receiver_offset, name="receiver_ds"
    )
    builder.Connect(receiver_hand.get_output_port(), receiver_ds_source.GetInputPort("hand_pose"))
    if s.receiver.behaviour == "fixed_site":
        rsite = AddHandTarget(
            builder, FixedSiteTarget(X_W_site_hand), "receiver_exchange_site"
        )
        builder.Connect(rsite.GetOutputPort("pose"), receiver_ds_source.GetInputPort("target_pose"))
    else:
        builder.Connect(
            giver_hand.get_output_port(), receiver_ds_source.GetInputPort("target_pose")
        )
    # What the receiver's fingers wait for: the giver's hand (with the grasp offset) within
    # reach; for every behaviour, also a receiver parked at a fixed site.
    grasp_target = AddDSVelocitySource(
        builder, receiver_pose_ds, receiver_offset, name="receiver_grasp_target"
    )
    builder.Connect(receiver_hand.get_output_port(), grasp_target.GetInputPort("hand_pose"))
    builder.Connect(giver_hand.get_output_port(), grasp_target.GetInputPort("target_pose"))
    pulls, pull_speed = receiver_pull_settings(s)
    grasp_logic = AddReceiverGraspLogic(
        builder, name="receiver_grasp_logic", time_step=dt,
        position_tolerance=s.receiver.reach_tolerance,
        grasp_force_threshold=s.receiver.grip_force_threshold,
        pull_speed=pull_speed,
        pull_distance=max(s.receiver.pull_distance, 1e-6),
        pulls=pulls,
    )
    builder.Connect(receiver_hand.get_output_port(), grasp_logic.GetInputPort("hand_pose"))
    fingers = AddFingerSensor(builder, plant, station.receiver_gripper, "receiver_finger_sensor")
    builder.Connect(fingers.GetOutputPort("finger_force"), grasp_logic.GetInputPort("finger_force"))
    builder.Connect(fingers.GetOutputPort("finger_width"), grasp_logic.GetInputPort("finger_width"))
    receiver_gripper = AddGripperCommand(
        builder, plant, station.receiver_gripper,
        station.finger_positions(False), station.finger_positions(True),
        name="receiver_gripper_command", closing_speed=0.1, time_step=dt,
    )
    builder.Connect(grasp_logic.GetOutputPort("grip"), receiver_gripper.GetInputPort("grip"))
    builder.Connect(grasp_logic.GetOutputPort("joint_grasp"), release.GetInputPort("joint_grasp"))
    builder.Connect(
        grasp_logic.GetOutputPort("motion_scale"), gate.GetInputPort("receiver_motion_scale")
    )
    builder.Connect(grasp_logic.GetOutputPort("joint_grasp"), gate.GetInputPort("joint_grasp"))

    builder.Connect(grasp_target.GetOutputPort("target"), grasp_logic.GetInputPort("target_pose"))
    if station.receiver_is_arm:
        receiver_q0 = np.radians(s.receiver.q0_deg)
        # The approach twist is filtered (a smooth start from rest); once the receiver closes
        # its fingers it stops at once and only its pull remains (grasp logic ``twist``).
        receiver_filter = AddVelocityFilter(
            builder, dt, s.velocity_filter_time_constant, "receiver_velocity_filter"
        )
        builder.Connect(
            receiver_ds_source.GetOutputPort("twist"), receiver_filter.GetInputPort("twist_desired")
        )
        builder.Connect(
            receiver_filter.GetOutputPort("twist_command"),
            grasp_logic.GetInputPort("twist_approach"),
        )
        rplant, rgrasp = st.add_control_arm(station.X_W_receiver_base)
        receiver_ik = _add_arm_ik(builder, s, plant, station.receiver_arm, rplant, rgrasp,
                                  receiver_q0, grasp_logic.GetOutputPort("twist"), "receiver")
        systems.update(receiver_filter=receiver_filter, receiver_ik=receiver_ik)
        receiver_twist_port = grasp_logic.GetOutputPort("twist")
        receiver_reference_port = receiver_ik.GetOutputPort("state_desired")
    else:
        # A floating human hand (its DS source only computes the DS target for the logs).
        X_W_exchange = (  # the receiver's grasp frame at the exchange
            X_W_site_hand @ st.GIVER_HAND_IN_GRASP.inverse() @ grasp_offset(s.grasp_separation)
        )
        if s.receiver.behaviour == "replay":
            t, p, Q = replay_poses(
                s.receiver.replay_file, X_W_exchange,
                station.X_W_receiver_base.translation() - station.X_W_giver_base.translation(),
                s.receiver.replay_start_frame, s.receiver.replay_rotation_scale,
            )
            hand = ReplayedHandTarget(t, p, Q, time_scale=s.receiver.replay_speed,
                                      smoothing_window=9)
            source = AddHandTarget(builder, hand, "receiver_replayed_hand")
        else:
            to_grasp = st.RECEIVER_HAND_IN_GRASP.inverse()  # the mount carries the grasp frame
            changes = [
                (float(ti), st.pose_from_config(pc.xyz, pc.rpy_deg) @ to_grasp)
                for ti, pc in zip(s.receiver.scripted_times, s.receiver.scripted_poses,
                                  strict=True)
            ]
            source = AddHandTarget(builder, ScriptedTarget(changes, 0.4), "receiver_scripted_hand")
        builder.Connect(
            grasp_logic.GetOutputPort("pull_offset"), source.GetInputPort("displacement")
        )
        mount = builder.AddSystem(st.HandMountReference())
        mount.set_name("receiver_hand_mount_reference")
        builder.Connect(source.GetOutputPort("pose"), mount.GetInputPort("pose"))
        builder.Connect(source.GetOutputPort("twist"), mount.GetInputPort("twist"))
        builder.Connect(
            mount.GetOutputPort("state_desired"),
            plant.get_desired_state_input_port(station.receiver_arm),
        )
        systems.update(receiver_hand_source=source, receiver_mount=mount)
        receiver_q0 = st.mount_coordinates(_first_pose(source))
        receiver_twist_port = source.GetOutputPort("twist")
        receiver_reference_port = mount.GetOutputPort("state_desired")

    if s.target_case != "fixed":
        builder.Connect(receiver_hand.get_output_port(), giver_ds.GetInputPort("target_pose"))

    if s.faults.is_active():
        systems.update(add_faults(
            builder, s, giver_load=giver_load, release=release, giver_ds=giver_ds,
            receiver_hand=receiver_hand, grasp_logic=grasp_logic,
            receiver_gripper=receiver_gripper, receiver_ds=receiver_ds_source,
            receiver_ik=systems.get("receiver_ik"),
        ))

    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role

        params = MeshcatVisualizerParams()
        params.role = Role.kIllustration
        params.publish_period = 1.0 / 30.0
        vis = MeshcatVisualizer.AddToBuilder(builder, station.scene_graph, meshcat, params)
        vis.set_name("meshcat_visualizer")

    loggers = {
        "giver_pose": LogVectorOutput(giver_hand.get_output_port(), builder, LOG_PERIOD),
        "receiver_pose": LogVectorOutput(receiver_hand.get_output_port(), builder, LOG_PERIOD),
        "object_pose": LogVectorOutput(object_pose.get_output_port(), builder, LOG_PERIOD),
        "giver_twist_command": LogVectorOutput(
            giver_filter.GetOutputPort("twist_command"), builder, LOG_PERIOD
        ),
        "receiver_twist_command": LogVectorOutput(receiver_twist_port, builder, LOG_PERIOD),
        "giver_load": LogVectorOutput(giver_load.GetOutputPort("load"), builder, LOG_PERIOD),
        "receiver_load": LogVectorOutput(
            receiver_load.GetOutputPort("load"), builder, LOG_PERIOD
        ),
        "giver_fingers": LogVectorOutput(
            plant.get_state_output_port(station.giver_gripper), builder, LOG_PERIOD
        ),
        "receiver_fingers": LogVectorOutput(
            plant.get_state_output_port(station.receiver_gripper), builder, LOG_PERIOD
        ),
        "release_phase": LogVectorOutput(release.GetOutputPort("phase"), builder, LOG_PERIOD),
        "receiver_phase": LogVectorOutput(
            grasp_logic.GetOutputPort("phase"), builder, LOG_PERIOD
        ),
        # The joint-level commands (desired states of the arms and grippers).
        "giver_reference": LogVectorOutput(
            giver_ik.GetOutputPort("state_desired"), builder, LOG_PERIOD
        ),
        "receiver_reference": LogVectorOutput(receiver_reference_port, builder, LOG_PERIOD),
        "giver_gripper_reference": LogVectorOutput(
            giver_gripper.GetOutputPort("desired_state"), builder, LOG_PERIOD
        ),
        "receiver_gripper_reference": LogVectorOutput(
            receiver_gripper.GetOutputPort("desired_state"), builder, LOG_PERIOD
        ),
        # The measured joint states of the arms (the receiver's: its arm's or its mount's).
        "giver_joints": LogVectorOutput(
            plant.get_state_output_port(station.giver_arm), builder, LOG_PERIOD
        ),
        "receiver_joints": LogVectorOutput(
            plant.get_state_output_port(station.receiver_arm), builder, LOG_PERIOD
        ),
    }
    for name, logger in loggers.items():
        logger.set_name(f"log_{name}")
    systems.update(
        giver_hand=giver_hand, receiver_hand=receiver_hand, object_pose=object_pose,
        giver_ds=giver_ds, giver_filter=giver_filter, giver_ik=giver_ik,
        giver_load=giver_load, receiver_load=receiver_load, release=release,
        giver_gripper=giver_gripper, receiver_ds=receiver_ds_source, grasp_logic=grasp_logic,
        receiver_fingers=fingers, receiver_gripper=receiver_gripper,
    )
    diagram = builder.Build()
    diagram.set_name(f"handover_{s.name}")
    return HandoverDiagram(
        diagram=diagram, station=station, scenario=s, giver_q0=giver_q0,
        receiver_q0=np.asarray(receiver_q0, float), systems=systems, loggers=loggers,
    )


def diagram_svg(scenario, model=None, max_depth: int = 1) -> str:
    """SVG text of the scenario's diagram (Graphviz ``dot`` through pydot)."""
    return diagram_to_svg(build_handover(scenario, model).diagram, max_depth)


def diagram_to_svg(diagram, max_depth: int = 1) -> str:
    """SVG text of a built Drake ``diagram`` (Graphviz ``dot`` through pydot)."""
    import pydot

    dot = diagram.GetGraphvizString(max_depth=max_depth)
    graphs = pydot.graph_from_dot_data(dot)
    if not graphs:
        raise ScenarioError("Drake produced an unreadable Graphviz description of the diagram")
    try:
        svg = graphs[0].create_svg()
    except (FileNotFoundError, OSError) as exc:
        raise ScenarioError(
            f"Graphviz 'dot' is needed to render the diagram ({exc}); install it with "
            "`apt-get install graphviz` (make install does this)"
        ) from None
    return svg.decode() if isinstance(svg, bytes) else svg


def _first_pose(source) -> RigidTransform:
    from handover_drake.systems.poses import pose_from_vector

    return pose_from_vector(source.pose_at(0.0))


__all__ = [
    "GiverCoordinator", "HandoverDiagram", "build_handover", "diagram_svg", "diagram_to_svg",
    "grasp_offset",
    "hand_target_offset",
    "load_pose_ds", "replay_poses",
]
