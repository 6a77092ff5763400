"""The handover station: one ``MultibodyPlant`` with the giver's and the receiver's arms.

Layout (world frame W, metres, z up): the giver's KUKA LWR4+ stands at the origin on a
pedestal, the receiver's arm (or, for a recorded or scripted human receiver, a floating
hand mount) faces it along x. Each arm carries a parallel gripper welded to its flange; the
welds are the wrist "force/torque sensors" (their reaction forces give the load along
gravity).

Modelling choices (see the models' comments for the numbers):

- The giver's arm is position controlled, stiff, as a KUKA in joint position mode: joint PD
  inside the plant (``drake:controller_gains``) whose desired-state input takes the
  integrated joint references of the differential IK; its own link weights are
  compensated exactly, as the LWR's internal gravity model does, by disabling gravity on
  its model instance.
- The receiver's arm is torque controlled and compliant, as a person's arm taking a load:
  the LWR4+ model without plant-internal PD (``receiver.desired_state`` is accepted and
  ignored), gravity **on**, its torques on ``receiver.feedforward_torque`` from the
  receiver controller's Cartesian impedance, which also compensates the arm's and
  gripper's gravity (:mod:`handover_drake.systems.impedance`).
- The grippers and the object keep their weight, so the wrist welds carry the gripper's
  and the held object's weight.
- Discrete plant (default 1 ms) with the SAP contact solver and point contact; each finger
  pad is a column of four spheres so that a held cylinder cannot pivot. The plant's
  settings are the scenario's ``plant`` (Drake's ``MultibodyPlantConfig``).

:func:`MakeStation` wraps plant, scene graph and sensors into one diagram named
``station`` exporting, per arm ARM in ``giver``, ``receiver`` (sizes, units, frames in its
docstring):

- inputs ``ARM.desired_state``, ``ARM.feedforward_torque`` (arms only),
  ``ARM.gripper.desired_state``;
- outputs ``ARM.state_estimated``, ``ARM.wrist_wrench``, ``ARM.gripper.state``,
  ``ARM.gripper.force``, ``ARM.gripper.width``, ``ARM.hand_pose``;
- simulation only: ``object_pose``, ``contact_results``, ``body_poses``, ``query_object``.

A hardware station exports the same names, so the controllers of
:mod:`~handover_drake.scenario.giver_controller` and
:mod:`~handover_drake.scenario.receiver_controller` connect to either. :func:`add_plant` adds the
plant and scene graph alone to a builder (for tests that wire the plant directly).
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
from pydrake.geometry import Box, IllustrationProperties, Rgba, RoleAssign
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
)
from pydrake.multibody.tree import FixedOffsetFrame
from pydrake.systems.framework import DiagramBuilder

from handover_drake.errors import ScenarioError
from handover_drake.evaluation.style import ROLE_COLOURS
from handover_drake.models import add_package, package_url
from handover_drake.scenario.frames import (
    FLANGE_TO_GRASP,
    GIVER_HAND_IN_GRASP,
    RECEIVER_HAND_IN_GRASP,
    object_in_grasp,
    pose_from_config,
)
from handover_drake.scenario.objects import OBJECTS
from handover_drake.scenario.wiring import ControllerInputs
from handover_drake.systems.gripper import AddFingerSensor
from handover_drake.systems.hand_mount import R_NOMINAL_RECEIVER
from handover_drake.systems.impedance import add_torque_controlled_arm
from handover_drake.systems.load_estimator import AddWristWrenchSensor
from handover_drake.systems.poses import AddPlantPoses

#: Finger opening when open (pad distance from the grasp frame's x-z plane), m.
FINGER_OPEN = 0.09
#: How far inside the object's surface a closed finger is commanded, m: with the finger PD
#: stiffness of 1000 N/m each pad presses with about 35 N (below the 40 N effort limit).
FINGER_SQUEEZE = 0.035
#: The floor slab (m): wide enough for both arms and anything they drop.
FLOOR_SIZE = 6.0
FLOOR_THICKNESS = 0.5

@dataclasses.dataclass
class Station:
    """The plant, its handles, and (from :func:`MakeStation`) the station subdiagram.

    Controllers never read the plant: they use the station diagram's ports and the
    constants here (base poses, gripper mass, gravity, finger positions), which a
    hardware station gives alike.
    """

    plant: MultibodyPlant
    scene_graph: object
    giver_arm: object
    giver_gripper: object
    receiver_arm: object  # an LWR4+ instance, or the floating hand mount
    receiver_gripper: object
    object_instance: object
    object_body: object
    giver_weld: object
    receiver_weld: object
    giver_grasp: object
    receiver_grasp: object
    receiver_is_arm: bool
    object_name: str
    object_half_width: float
    gripper_mass: float
    X_W_giver_base: RigidTransform
    X_W_receiver_base: RigidTransform
    #: The station subdiagram (:func:`MakeStation`); None for a bare :func:`add_plant`.
    diagram: object = None
    #: The station diagram's inputs: which must be wired (:func:`MakeStation`).
    inputs: ControllerInputs | None = None

    @property
    def gravity(self) -> np.ndarray:
        """The gravity vector of the world (m/s², world frame)."""
        return np.asarray(self.plant.gravity_field().gravity_vector(), float).copy()

    def finger_positions(self, closed: bool) -> np.ndarray:
        """Finger joint targets (m) for an open or a force-limited closed grip."""
        q = max(self.object_half_width - FINGER_SQUEEZE, 0.0) if closed else FINGER_OPEN
        return np.array([q, q])


def _add_arm(plant, parser_prefix_plant, prefix: str, X_WB: RigidTransform):
    parser = Parser(parser_prefix_plant, prefix)
    add_package(parser)
    (arm,) = parser.AddModels(url=package_url("lwr4.urdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", arm), X_WB)
    return arm


def add_control_arm(X_WB: RigidTransform, time_step: float = 0.0) -> tuple:
    """A plant of one arm alone (the differential-IK model) with its grasp frame.

    Returns ``(plant, grasp_frame)``; the plant is finalised.
    """
    plant = MultibodyPlant(time_step)
    arm = _add_arm(plant, plant, "control", X_WB)
    grasp = plant.AddFrame(
        _fixed_frame("grasp", plant.GetFrameByName("tool0", arm), [0, 0, FLANGE_TO_GRASP])
    )
    plant.Finalize()
    return plant, grasp


#: The arm models' accent colour (KUKA orange), recoloured in the role's colour.
ACCENT_RGBA = (1.0, 0.45, 0.0)


def colour_by_role(plant, scene_graph, instances: dict) -> None:
    """Give the replay the figures' colour key (:data:`~handover_drake.evaluation.style
    .ROLE_COLOURS`): each arm's accent links and the whole object in its role's colour.
    Illustration only: proximity geometry (contact) is untouched. SceneGraph warns that a
    visualizer already initialised would not see the change; none exists yet while the
    station is built, so that warning is held back here."""
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.ERROR)
    try:
        _recolour(plant, scene_graph, instances)
    finally:
        drake_log.setLevel(level)


def _recolour(plant, scene_graph, instances: dict) -> None:
    inspector = scene_graph.model_inspector()
    for role, role_instances in instances.items():
        rgb = tuple(int(ROLE_COLOURS[role][i:i + 2], 16) / 255.0 for i in (1, 3, 5))
        for instance in role_instances:
            for body_index in plant.GetBodyIndices(instance):
                for geometry in plant.GetVisualGeometriesForBody(plant.get_body(body_index)):
                    props = inspector.GetIllustrationProperties(geometry)
                    if props is None or not props.HasProperty("phong", "diffuse"):
                        continue
                    diffuse = props.GetProperty("phong", "diffuse")
                    accent = np.allclose([diffuse.r(), diffuse.g(), diffuse.b()], ACCENT_RGBA)
                    if role != "object" and not accent:
                        continue
                    new = IllustrationProperties(props)
                    new.UpdateProperty("phong", "diffuse", Rgba(*rgb, diffuse.a()))
                    scene_graph.AssignRole(plant.get_source_id(), geometry, new,
                                           RoleAssign.kReplace)


def _fixed_frame(name, parent, xyz):
    return FixedOffsetFrame(name, parent, RigidTransform(np.asarray(xyz, float)))


def add_plant(builder: DiagramBuilder, scenario) -> Station:
    """Add the plant and scene graph of ``scenario`` to ``builder`` and finalise the plant
    (the multibody part of :func:`MakeStation`, for tests that wire the plant directly)."""
    if scenario.object not in OBJECTS:
        raise ScenarioError(
            f"unknown object {scenario.object!r}; choose one of {sorted(OBJECTS)}"
        )
    try:
        plant, scene_graph = AddMultibodyPlant(scenario.plant, builder)
    except RuntimeError as exc:
        raise ScenarioError(f"invalid plant settings: {exc}") from None
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")

    X_WG = pose_from_config(scenario.giver.base_xyz, scenario.giver.base_rpy_deg)
    X_WR = pose_from_config(scenario.receiver.base_xyz, scenario.receiver.base_rpy_deg)
    giver_arm = _add_arm(plant, plant, "giver", X_WG)
    receiver_is_arm = scenario.receiver.behaviour in ("arm_ds", "fixed_site")
    if receiver_is_arm:
        receiver_arm = add_torque_controlled_arm(plant, X_WR, "receiver",
                                                 scenario.receiver.joint_damping)
    else:
        receiver_arm = add_floating_hand_mount(plant)
    receiver_X_FP = RigidTransform() if receiver_is_arm else _mount_to_palm()
    grippers, welds, obj = add_grippers_object_and_floor(plant, giver_arm, receiver_arm,
                                                         receiver_X_FP, scenario.object)
    add_pedestals_and_table(plant, X_WG, X_WR if receiver_is_arm else None)
    plant.set_gravity_enabled(giver_arm, False)
    plant.set_gravity_enabled(receiver_arm, receiver_is_arm)  # compensated by its controller
    plant.Finalize()
    colour_by_role(plant, scene_graph, {"giver": [giver_arm], "receiver": [receiver_arm],
                                        "object": [obj]})
    return station_of_plant(plant, scene_graph, scenario, (giver_arm, receiver_arm), grippers,
                            welds, obj, receiver_is_arm, X_WG, X_WR)


def add_floating_hand_mount(plant):
    """The receiver's floating hand mount (``models/floating_hand_mount.urdf``) welded to the
    world; returns its model instance."""
    parser = Parser(plant, "receiver")
    add_package(parser)
    (mount,) = parser.AddModels(url=package_url("floating_hand_mount.urdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("mount_base", mount))
    return mount


def add_grippers_object_and_floor(plant, giver_arm, receiver_arm, receiver_X_FP,
                                  object_name: str):
    """A gripper welded to each arm's flange (the receiver's palm at ``receiver_X_FP`` in its
    flange frame), the object ``object_name`` and the floor; returns ``(grippers, welds,
    object instance)``."""
    grippers, welds = [], []
    for prefix, arm, X_FP in (("giver", giver_arm, RigidTransform()),
                              ("receiver", receiver_arm, receiver_X_FP)):
        parser = Parser(plant, prefix)
        add_package(parser)
        (gripper,) = parser.AddModels(url=package_url("parallel_gripper.urdf"))
        welds.append(plant.WeldFrames(plant.GetFrameByName("tool0", arm),
                                      plant.GetFrameByName("palm", gripper), X_FP))
        grippers.append(gripper)
    parser = Parser(plant)
    add_package(parser)
    (obj,) = parser.AddModels(url=package_url(OBJECTS[object_name].file))
    # The floor catches a dropped object: a thick slab with its top at z = 0 (a HalfSpace
    # would make Drake warn on every build that it does not support deformable contact).
    plant.RegisterCollisionGeometry(
        plant.world_body(), RigidTransform([0.0, 0.0, -FLOOR_THICKNESS / 2]),
        Box(FLOOR_SIZE, FLOOR_SIZE, FLOOR_THICKNESS), "floor", CoulombFriction(0.8, 0.6),
    )
    return grippers, welds, obj


def station_of_plant(plant, scene_graph, scenario, arms, grippers, welds, obj,
                     receiver_is_arm: bool, X_WG, X_WR) -> Station:
    """The :class:`Station` record of a finalised plant (no diagram yet)."""
    gripper_mass = sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(grippers[0]))
    return Station(
        plant=plant, scene_graph=scene_graph, giver_arm=arms[0], giver_gripper=grippers[0],
        receiver_arm=arms[1], receiver_gripper=grippers[1], object_instance=obj,
        object_body=plant.GetBodyByName("object", obj), giver_weld=welds[0],
        receiver_weld=welds[1], giver_grasp=plant.GetFrameByName("grasp", grippers[0]),
        receiver_grasp=plant.GetFrameByName("grasp", grippers[1]),
        receiver_is_arm=receiver_is_arm, object_name=scenario.object,
        object_half_width=OBJECTS[scenario.object].half_width,
        gripper_mass=float(gripper_mass), X_W_giver_base=X_WG, X_W_receiver_base=X_WR,
    )


#: Height of the shipped pedestal (models/pedestal.sdf), m: the arms' base height in every
#: scenario preset.
PEDESTAL_HEIGHT = 0.60


def add_pedestals_and_table(plant, X_W_giver_base: RigidTransform,
                            X_W_receiver_base: RigidTransform | None) -> dict:
    """Stand the arms on pedestals at a table (``models/pedestal.sdf``, ``models/table.sdf``),
    all welded to the world; the arms keep their base poses.

    - a pedestal under each arm base that is ``PEDESTAL_HEIGHT`` above the floor and upright
      (its top at the base; any other base is left without one, as no column of that
      height is shipped); a floating receiver hand (``X_W_receiver_base`` None) has none;
    - the table on the floor midway between the giver's base and the receiver's (when the
      receiver is an arm), its long side along the line between them; with a floating
      receiver hand, 0.75 m in front of the giver along its base's x axis.

    Both have collision geometry (a dropped object lands on the table top), below every
    path the hands and the object take in the presets. Returns the model instances.
    """
    added = {}
    for name, X_WB in (("giver", X_W_giver_base), ("receiver", X_W_receiver_base)):
        if X_WB is None:
            continue
        upright = abs(X_WB.rotation().matrix()[2, 2] - 1.0) < 1e-9
        if not (upright and abs(X_WB.translation()[2] - PEDESTAL_HEIGHT) < 1e-3):
            continue
        parser = Parser(plant, name)
        add_package(parser)
        (ped,) = parser.AddModels(url=package_url("pedestal.sdf"))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("pedestal", ped),
                         RigidTransform(X_WB.rotation(), X_WB.translation()))
        added[f"{name}_pedestal"] = ped
    pg = X_W_giver_base.translation()
    if X_W_receiver_base is not None:
        pr = X_W_receiver_base.translation()
    else:
        pr = pg + 1.5 * X_W_giver_base.rotation().matrix()[:, 0]
    d = pr[:2] - pg[:2]
    yaw = float(np.arctan2(d[1], d[0])) if np.linalg.norm(d) > 1e-9 else 0.0
    centre = np.array([(pg[0] + pr[0]) / 2, (pg[1] + pr[1]) / 2, 0.0])
    parser = Parser(plant)
    add_package(parser)
    (table,) = parser.AddModels(url=package_url("table.sdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table", table),
                     RigidTransform(RotationMatrix.MakeZRotation(yaw), centre))
    added["table"] = table
    return added


def _mount_to_palm() -> RigidTransform:
    """Palm pose on the floating mount's last link M: the grasp frame lands on M's origin,
    rotated by the nominal receiver orientation (so the mount's angles are near zero and far
    from the gimbal lock of its z-y-x rotations)."""
    R0 = R_NOMINAL_RECEIVER
    return RigidTransform(R0, -(R0.matrix() @ np.array([0.0, 0.0, FLANGE_TO_GRASP])))


def set_initial_state(
    station: Station, plant_context, giver_q0, receiver_q0, grip_below_centre: float,
    object_mass: float = 0.0,
):
    """Arms at their initial joint angles (rad), the object in the giver's closed grip
    (``grip_below_centre`` m below its centre), the receiver's fingers open, all at rest.

    ``receiver_q0`` is the receiver arm's joints, or the floating mount's coordinates.
    ``object_mass`` > 0 (kg) replaces the object model's mass (its inertia scales with it).
    """
    plant = station.plant
    if object_mass > 0.0:
        station.object_body.SetMass(plant_context, float(object_mass))
    plant.SetPositions(plant_context, station.giver_arm, np.asarray(giver_q0, float))
    plant.SetPositions(plant_context, station.receiver_arm, np.asarray(receiver_q0, float))
    w = station.object_half_width
    plant.SetPositions(plant_context, station.giver_gripper, np.array([w, w]) - 2e-4)
    plant.SetPositions(plant_context, station.receiver_gripper, np.full(2, FINGER_OPEN))
    X_WGrasp = station.giver_grasp.CalcPoseInWorld(plant_context)
    X_WO = X_WGrasp @ object_in_grasp(grip_below_centre)
    plant.SetFreeBodyPose(plant_context, station.object_body, X_WO)
    plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))


def _export_arm(builder, station: Station, prefix: str, arm, gripper, weld, poses,
                is_arm: bool) -> None:
    plant = station.plant
    builder.ExportInput(plant.get_desired_state_input_port(arm), f"{prefix}.desired_state")
    if is_arm:
        builder.ExportInput(plant.get_actuation_input_port(arm), f"{prefix}.feedforward_torque")
    builder.ExportOutput(plant.get_state_output_port(arm), f"{prefix}.state_estimated")
    wrench = AddWristWrenchSensor(
        builder, plant, weld, plant.GetBodyByName("palm", gripper), name=f"{prefix}_wrist_sensor",
        child_pose=poses.GetOutputPort(f"{prefix}.wrist_pose"),
    )
    builder.ExportOutput(wrench.get_output_port(), f"{prefix}.wrist_wrench")
    builder.ExportInput(
        plant.get_desired_state_input_port(gripper), f"{prefix}.gripper.desired_state"
    )
    builder.ExportOutput(plant.get_state_output_port(gripper), f"{prefix}.gripper.state")
    fingers = AddFingerSensor(builder, plant, gripper, f"{prefix}_finger_sensor")
    builder.ExportOutput(fingers.GetOutputPort("finger_force"), f"{prefix}.gripper.force")
    builder.ExportOutput(fingers.GetOutputPort("finger_width"), f"{prefix}.gripper.width")
    builder.ExportOutput(poses.GetOutputPort(f"{prefix}.hand_pose"), f"{prefix}.hand_pose")


def MakeStation(scenario) -> Station:
    """The simulated station of ``scenario`` as one diagram named ``station``.

    Plant (both arms or the receiver's floating hand mount, both grippers, the object, the
    floor), scene graph and sensors, exporting (ARM in ``giver``, ``receiver``):

    ===============================  =====  ====================================================
    port                             size   meaning (units, frame)
    ===============================  =====  ====================================================
    in  ``ARM.desired_state``        14/12  joint PD target ``[q_d; v_d]`` (rad, rad/s); the
                                            floating mount's ``[x y z yaw pitch roll]`` + rates
    in  ``ARM.feedforward_torque``   7      added to the joint PD's torque (N·m); arms only;
                                            the giver's may stay unwired (0)
    in  ``ARM.gripper.desired_state`` 4     finger targets and rates ``[q; v]`` (m, m/s)
    out ``ARM.state_estimated``      14/12  measured ``[q; v]`` of the arm (or mount)
    out ``ARM.wrist_wrench``         6      ``[torque; force]`` on the gripper at the wrist
                                            flange, world frame (N·m, N)
    out ``ARM.gripper.state``        4      finger positions and velocities (m, m/s)
    out ``ARM.gripper.force``        1      squeeze force of the fingers (N)
    out ``ARM.gripper.width``        1      finger opening (m)
    out ``ARM.hand_pose``            7      the hand frame H (paper, section 3) in the world,
                                            ``[x y z qw qx qy qz]`` (what motion capture gives)
    out ``object_pose``              7      the object's frame in the world (simulation only)
    out ``contact_results``,         -      the plant's and scene graph's (simulation only)
        ``body_poses``,
        ``query_object``
    ===============================  =====  ====================================================

    A hardware station (LCM) exports the same ports, so the controllers
    (:mod:`~handover_drake.scenario.giver_controller`,
    :mod:`~handover_drake.scenario.receiver_controller`) connect to either.
    """
    builder = DiagramBuilder()
    station = add_plant(builder, scenario)
    plant = station.plant
    # One forward-kinematics pass per state for every pose the station reports.
    poses = AddPlantPoses(builder, plant, {
        "giver.hand_pose": (station.giver_grasp, GIVER_HAND_IN_GRASP),
        "giver.wrist_pose": (station.giver_weld.child_body().body_frame(), None),
        "receiver.hand_pose": (station.receiver_grasp, RECEIVER_HAND_IN_GRASP),
        "receiver.wrist_pose": (station.receiver_weld.child_body().body_frame(), None),
        "object_pose": (station.object_body.body_frame(), None),
    }, name="poses")
    _export_arm(builder, station, "giver", station.giver_arm, station.giver_gripper,
                station.giver_weld, poses, True)
    _export_arm(builder, station, "receiver", station.receiver_arm, station.receiver_gripper,
                station.receiver_weld, poses, station.receiver_is_arm)
    builder.ExportOutput(poses.GetOutputPort("object_pose"), "object_pose")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(station.scene_graph.get_query_output_port(), "query_object")
    diagram = builder.Build()
    diagram.set_name("station")
    station.diagram = diagram
    exported = [diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())]
    station.inputs = ControllerInputs(
        tuple(n for n in exported if n not in STATION_OPTIONAL_INPUTS),
        {n: why for n, why in STATION_OPTIONAL_INPUTS.items() if n in exported})
    return station


#: Station inputs a handover may leave unwired, and what the station does then.
STATION_OPTIONAL_INPUTS = {
    "giver.feedforward_torque": "0 N·m: the stiff position-controlled giver adds none",
}


def AddStation(builder: DiagramBuilder, scenario) -> Station:
    """Add :func:`MakeStation`'s diagram to ``builder`` and return the station."""
    station = MakeStation(scenario)
    builder.AddSystem(station.diagram)
    return station
