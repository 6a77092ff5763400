"""Poses on vector ports, and the pose of a plant frame as a 7-vector.

A pose travels between systems as ``[x, y, z, qw, qx, qy, qz]``: the position
in metres and a scalar-first unit quaternion, both in the world frame W.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer

from handover_drake.errors import HandoverError
from handover_drake.geometry import UNIT_QUATERNION_TOLERANCE


def pose_vector(X: RigidTransform) -> np.ndarray:
    """7-vector ``[x, y, z, qw, qx, qy, qz]`` of a pose (quaternion with ``qw ≥ 0``)."""
    q = X.rotation().ToQuaternion().wxyz()
    if q[0] < 0.0:
        q = -q
    return np.concatenate([X.translation(), q])


def checked_pose_vector(x) -> np.ndarray:
    """``x`` as a float 7-vector ``[x, y, z, qw, qx, qy, qz]`` with a renormalised quaternion.

    Raises :class:`HandoverError` if the vector has the wrong size, is not
    finite, or its quaternion is not unit length within
    :data:`~handover_drake.geometry.UNIT_QUATERNION_TOLERANCE`.
    """
    a = np.array(x, dtype=float)
    if a.shape != (7,):
        raise HandoverError(
            f"a pose vector must have 7 entries [x, y, z, qw, qx, qy, qz]; got shape {a.shape}"
        )
    if not math.isfinite(float(a @ a)):  # cheap test; finite squares ⇔ finite entries here
        raise HandoverError(f"the pose vector contains a non-finite value: {a.tolist()}")
    q = a[3:]
    norm = math.sqrt(float(q @ q))
    if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
        raise HandoverError(
            f"the pose vector's quaternion {q.tolist()} has norm {norm:.6g}, not 1; poses are "
            "[x, y, z, qw, qx, qy, qz] with a scalar-first unit quaternion"
        )
    a[3:] /= norm
    return a


def compose_pose(x_WT, p_TD, q_TD) -> np.ndarray:
    """The 7-vector of ``X_WD = X_WT · X_TD`` in float arithmetic (one pose in a control
    loop): ``p = p_WT + R_WT p_TD``, ``Q = Q_WT ⊗ Q_TD`` (eq. 26) with ``qw ≥ 0``.

    ``x_WT`` is a checked pose vector (:func:`checked_pose_vector`), ``p_TD`` (3) and
    ``q_TD`` (4, unit, scalar-first) the constant offset.
    """
    px, py, pz, w, x, y, z = x_WT.tolist() if isinstance(x_WT, np.ndarray) else x_WT
    ox, oy, oz = p_TD
    w2, x2, y2, z2 = q_TD
    # R_WT p_TD = p_TD + 2 w (ε × p_TD) + 2 ε × (ε × p_TD) for the unit quaternion [w, ε].
    cx, cy, cz = y * oz - z * oy, z * ox - x * oz, x * oy - y * ox
    dx, dy, dz = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
    q = [w * w2 - x * x2 - y * y2 - z * z2,
         w * x2 + w2 * x + y * z2 - z * y2,
         w * y2 + w2 * y + z * x2 - x * z2,
         w * z2 + w2 * z + x * y2 - y * x2]
    if q[0] < 0.0:
        q = [-c for c in q]
    return np.array([px + ox + 2.0 * (w * cx + dx), py + oy + 2.0 * (w * cy + dy),
                     pz + oz + 2.0 * (w * cz + dz), *q])


def pose_from_vector(x) -> RigidTransform:
    """``RigidTransform`` of a 7-vector ``[x, y, z, qw, qx, qy, qz]``.

    Raises :class:`HandoverError` if the vector has the wrong size, is not
    finite, or its quaternion is not unit length within
    :data:`~handover_drake.geometry.UNIT_QUATERNION_TOLERANCE` (within it, it is renormalised).
    """
    a = checked_pose_vector(x)
    return RigidTransform(Quaternion(a[3:]), a[:3])


class PoseOffset(LeafSystem):
    """A pose composed with a constant offset: ``X_WD = X_WT · X_TD``.

    E.g. the receiver's view of the object turned into the giver's hand pose that a
    nominal grip on the seen object implies (``X_TD`` = the giver's hand in the object's
    frame).

    Input ports:
        pose (7): X_WT, world, ``[x, y, z, qw, qx, qy, qz]``, m.

    Output ports:
        pose (7): X_WD, world, same layout.
    """

    def __init__(self, X_TD: RigidTransform):
        super().__init__()
        X_TD = RigidTransform(X_TD)
        self._p = X_TD.translation().tolist()
        self._q = X_TD.rotation().ToQuaternion().wxyz().tolist()
        self._in = self.DeclareVectorInputPort("pose", 7)
        self.DeclareVectorOutputPort("pose", 7, self._calc)

    def _calc(self, context, output):
        x = checked_pose_vector(self._in.Eval(context))
        output.SetFromVector(compose_pose(x, self._p, self._q))


class FramePoseSource(LeafSystem):
    """The world pose of one frame of a plant (or of a frame P fixed to it) as a 7-vector.

    ``X_FP`` (default identity) is a constant pose of the reported frame P in ``frame``.

    Input ports:
        body_poses: the plant's ``get_body_poses_output_port()`` (list of X_WB).

    Output ports:
        pose (7): X_WP, ``[x, y, z, qw, qx, qy, qz]`` in the world frame (m, unit
            quaternion).
    """

    def __init__(self, plant, frame, X_FP: RigidTransform | None = None):
        super().__init__()
        self._body_index = int(frame.body().index())
        self._X_BF = frame.GetFixedPoseInBodyFrame()
        if X_FP is not None:
            self._X_BF = self._X_BF @ X_FP
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareVectorOutputPort("pose", 7, self._calc_pose)

    def _calc_pose(self, context, output):
        X_WB = self.get_input_port(0).Eval(context)[self._body_index]
        output.SetFromVector(pose_vector(X_WB @ self._X_BF))


def AddFramePoseSource(
    builder, plant, frame, name: str | None = None, X_FP: RigidTransform | None = None
) -> FramePoseSource:
    """Add a :class:`FramePoseSource` for ``frame`` and connect the plant's body poses to it."""
    system = builder.AddNamedSystem(name or f"{frame.name()}_pose", FramePoseSource(
        plant, frame, X_FP))
    builder.Connect(plant.get_body_poses_output_port(), system.get_input_port(0))
    return system


class PlantPoseVector(LeafSystem):
    """The world poses of several plant frames, stacked, from one forward-kinematics pass
    per state (the Python part of :class:`PlantPoses`).

    The plant's state is copied into a context of the plant held by this system, whose
    forward kinematics (Drake's, in C++) is evaluated once; only the bodies of ``frames``
    are converted to Python (not the list of every body pose that the plant's
    ``body_poses`` port would give).

    ``frames``: ``{name: (frame, X_FP or None)}``; entry ``name`` reports the frame P fixed
    at ``X_FP`` (default identity) in ``frame``.

    Input ports:
        plant_state: the plant's ``get_state_output_port()`` ``[q; v]``.

    Output ports:
        poses (7 per frame): X_WP of each entry of ``frames`` in order, ``[x, y, z, qw, qx,
            qy, qz]`` in the world frame (m, unit quaternion); computed once per state.
    """

    def __init__(self, plant, frames: dict):
        super().__init__()
        if not frames:
            raise HandoverError("PlantPoses needs at least one frame to report")
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._targets = []
        for name, (frame, X_FP) in frames.items():
            X_BP = frame.GetFixedPoseInBodyFrame()
            if X_FP is not None:
                X_BP = X_BP @ X_FP
            self._targets.append((name, frame.body(), X_BP))
        self.names = [name for name, _, _ in self._targets]
        self._state = self.DeclareVectorInputPort(
            "plant_state", plant.num_positions() + plant.num_velocities()
        )
        self.DeclareVectorOutputPort("poses", 7 * len(self._targets), self._calc_poses,
                                     prerequisites_of_calc={self._state.ticket()})

    def _calc_poses(self, context, output):
        plant, pc = self._plant, self._plant_context
        plant.SetPositionsAndVelocities(pc, self._state.Eval(context))
        poses = output.get_mutable_value()
        for i, (_, body, X_BP) in enumerate(self._targets):
            poses[7 * i:7 * i + 7] = pose_vector(plant.EvalBodyPoseInWorld(pc, body) @ X_BP)


class PlantPoses(Diagram):
    """The world poses of several plant frames, from one forward-kinematics pass per state.

    One system for all the poses a diagram reads (the hands, the wrists, the object): a
    :class:`PlantPoseVector` (``pose_vector``, one Python evaluation per plant state)
    split into one port per frame by a C++ ``Demultiplexer`` (``split``), so that the
    readers of several poses of one state cost a single Python call.

    ``frames``: ``{port name: (frame, X_FP or None)}``; port ``name`` reports the frame P
    fixed at ``X_FP`` (default identity) in ``frame``.

    Input ports:
        plant_state: the plant's ``get_state_output_port()`` ``[q; v]``.

    Output ports:
        one per entry of ``frames`` (7): X_WP, ``[x, y, z, qw, qx, qy, qz]`` in the world
            frame (m, unit quaternion).
    """

    def __init__(self, plant, frames: dict):
        super().__init__()
        builder = DiagramBuilder()
        self.pose_vector = builder.AddNamedSystem("pose_vector", PlantPoseVector(plant, frames))
        names = self.pose_vector.names
        split = builder.AddNamedSystem("split", Demultiplexer(7 * len(names), 7))
        builder.Connect(self.pose_vector.get_output_port(), split.get_input_port())
        builder.ExportInput(self.pose_vector.get_input_port(), "plant_state")
        for i, name in enumerate(names):
            builder.ExportOutput(split.get_output_port(i), name)
        builder.BuildInto(self)


def AddPlantPoses(builder, plant, frames: dict, name: str = "poses") -> PlantPoses:
    """Add a :class:`PlantPoses` of ``frames`` and connect the plant's state to it."""
    system = builder.AddNamedSystem(name, PlantPoses(plant, frames))
    builder.Connect(plant.get_state_output_port(), system.get_input_port(0))
    return system
