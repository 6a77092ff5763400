"""Commands and sensing for a two-finger gripper held by plant-internal joint PD.

Each finger is a prismatic joint whose position is its distance from the grasp
frame's mid-plane (so the opening is the sum of the finger positions), driven
by a PD controller inside the plant (``drake:controller_gains``) whose target
is the instance's desired-state input. A closed target inside the object plus
the PD effort limit gives a force-limited grip.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from handover_drake.errors import HandoverError
from handover_drake.geometry import quaternion_to_rotation_matrix


class GripperCommand(LeafSystem):
    """Finger position targets from a grip command, moved at a finite finger speed.

    The targets move from their current value toward ``closed_positions`` (grip
    1) or ``open_positions`` (grip 0) at ``closing_speed`` / ``opening_speed``
    (m/s per finger), the paper's "fingers close with a predefined velocity".
    With ``free_closing_speed`` and ``contact_positions`` given, closing fingers outside
    ``contact_positions`` (m; where they are still clear of the object) move at
    ``free_closing_speed`` and slow to ``closing_speed`` from there on, as a hand's grip
    closes fast and slows before touching. Their optional input ``object_offset`` (1, m)
    says where the object's axis is along the closing axis (from the grasp frame's
    mid-plane toward the first finger): the first finger's contact position moves out by it,
    the second's in (seen by the hand's own eyes, :class:`ClosingAxisOffset`).

    **Light hold** (``finger_stiffness`` given: the fingers' PD stiffness, N/m): a grip in
    ``[0.25, 0.75)`` (:data:`~handover_drake.systems.release.GRIP_LIGHT`) squeezes with
    ``hold_force`` N per finger: at every update the targets step to
    ``hold_force / finger_stiffness`` inside where the fingers are (their own sensing,
    ``finger_state``), at rest (a target moving out at the opening speed would drag the
    fingers off the object), so the PD presses with that force whatever the contact's own
    compliance (targets latched at the firm grip's sunk-in positions would press harder
    as the contact relaxes). Without ``finger_stiffness``
    a grip of 0.5 or more closes.

    Input ports:
        grip (1): 1 close, 0 open (threshold 0.5; with a light hold: ≥ 0.75 close, ≥ 0.25
            the light hold, else open).
        finger_state (2n, light hold only): the fingers' positions and rates, m, m/s.
        hold_force (1, light hold only): the light hold's squeeze per finger, N.

    Output ports:
        desired_state (2n): ``[q_d; v_d]`` for the plant's
            ``get_desired_state_input_port(gripper_instance)``: finger targets, m,
            and their rates, m/s.
    """

    def __init__(
        self,
        open_positions,
        closed_positions,
        *,
        closing_speed: float,
        opening_speed: float,
        time_step: float,
        initially_closed: bool,
        free_closing_speed: float | None = None,
        contact_positions=None,
        finger_stiffness: float | None = None,
    ):
        super().__init__()
        q_open = np.asarray(open_positions, dtype=float).ravel()
        q_closed = np.asarray(closed_positions, dtype=float).ravel()
        if q_open.shape != q_closed.shape or q_open.size == 0:
            raise HandoverError(
                f"open and closed finger positions must have one equal size; got "
                f"{q_open.shape} and {q_closed.shape}"
            )
        for name, value in (
            ("closing_speed", closing_speed),
            ("opening_speed", opening_speed),
            ("time_step", time_step),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise HandoverError(f"{name} must be positive; got {value}")
        self._q_open, self._q_closed = q_open, q_closed
        self._speeds = (float(opening_speed), float(closing_speed))
        self._free = None
        if free_closing_speed is not None:
            q_contact = np.asarray(contact_positions, dtype=float).ravel()
            if not (math.isfinite(free_closing_speed) and free_closing_speed > 0.0):
                raise HandoverError(
                    f"free_closing_speed must be positive; got {free_closing_speed}")
            if q_contact.shape != q_open.shape or not np.all(np.isfinite(q_contact)):
                raise HandoverError(
                    f"contact_positions must be {q_open.size} finite finger positions; got "
                    f"{q_contact}")
            self._free = (float(free_closing_speed), q_contact)
            if q_open.size != 2:
                raise HandoverError("two-speed closing needs a two-finger gripper")
            self._offset = self.DeclareVectorInputPort("object_offset", 1)
        self.time_step = float(time_step)
        n = q_open.size
        self._grip = self.DeclareVectorInputPort("grip", 1)
        # State: the finger targets and their current rates.
        x0 = np.concatenate([q_closed if initially_closed else q_open, np.zeros(n)])
        self._state = self.DeclareDiscreteState(BasicVector(x0))
        self._stiffness = None
        if finger_stiffness is not None:
            if not (math.isfinite(finger_stiffness) and finger_stiffness > 0.0):
                raise HandoverError(
                    f"finger_stiffness must be a positive stiffness in N/m; got {finger_stiffness}")
            self._stiffness = float(finger_stiffness)
            self._finger_state = self.DeclareVectorInputPort("finger_state", 2 * n)
            self._hold_force = self.DeclareVectorInputPort("hold_force", 1)
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
        self.DeclareStateOutputPort("desired_state", self._state)

    def _light_hold_goal(self, context, grip: float):
        """The light hold's targets for the grip command ``grip``, or None outside a light
        hold."""
        if not 0.25 <= grip < 0.75:
            return None
        n = self._q_open.size
        q = self._finger_state.Eval(context)[:n]
        depth = max(float(self._hold_force.Eval(context)[0]), 0.0) / self._stiffness
        return np.maximum(q - depth, np.minimum(self._q_closed, self._q_open))

    def _update(self, context, discrete_state):
        n = self._q_open.size
        q = context.get_discrete_state(self._state).value()[:n]
        grip = self._grip.Eval(context)[0]
        closing = grip >= (0.5 if self._stiffness is None else 0.75)
        light = None if self._stiffness is None else self._light_hold_goal(context, grip)
        if light is not None:
            discrete_state.get_mutable_vector(int(self._state)).SetFromVector(
                np.concatenate([light, np.zeros(n)]))
            return
        goal = self._q_closed if closing else self._q_open
        max_step = np.full(n, self._speeds[int(closing)] * self.time_step)
        if closing and self._free is not None:
            # Fast while clear of the object (toward closed = decreasing q), then slow.
            speed, q_contact = self._free
            if self._offset.HasValue(context):
                d = float(self._offset.Eval(context)[0])
                q_contact = q_contact + np.array([d, -d])
            clear = q - q_contact
            fast = speed * self.time_step
            max_step = np.where(clear > 0.0, np.minimum(fast, clear + max_step), max_step)
        step = np.clip(goal - q, -max_step, max_step)
        discrete_state.get_mutable_vector(int(self._state)).SetFromVector(
            np.concatenate([q + step, step / self.time_step])
        )


class ClosingAxisOffset(LeafSystem):
    """Where the object lies along a gripper's closing axis, from two hand poses.

    The object is centred between the fingers when the hand is at ``centred_pose`` (e.g.
    the receiver's grasp target on the perceived giver hand); its axis is then at that
    pose's origin. The output is that origin's coordinate along ``closing_axis`` (the
    closing axis toward the first finger, in the hand frame of ``hand_pose``).

    Input ports:
        hand_pose (7): the hand frame now, world, ``[x, y, z, qw, qx, qy, qz]``, m.
        centred_pose (7): the hand frame for a centred grasp, world, same layout.

    Output ports:
        offset (1): the object's axis along ``closing_axis`` from the hand's mid-plane, m.
    """

    def __init__(self, closing_axis=(1.0, 0.0, 0.0)):
        super().__init__()
        a = np.asarray(closing_axis, dtype=float).ravel()
        if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-9:
            raise HandoverError(f"closing_axis must be a non-zero 3-vector; got {closing_axis}")
        self._axis = a / np.linalg.norm(a)
        self._hand = self.DeclareVectorInputPort("hand_pose", 7)
        self._centred = self.DeclareVectorInputPort("centred_pose", 7)
        self.DeclareVectorOutputPort("offset", 1, self._calc)

    def offset(self, hand_pose, centred_pose) -> float:
        """The output for two 7-vector poses."""
        hand = np.asarray(hand_pose, float)
        c = np.asarray(centred_pose, float)
        R = quaternion_to_rotation_matrix(hand[3:] / np.linalg.norm(hand[3:]))
        return float(self._axis @ (R.T @ (c[:3] - hand[:3])))

    def _calc(self, context, output):
        output.SetAtIndex(0, self.offset(self._hand.Eval(context), self._centred.Eval(context)))


class FingerSensor(LeafSystem):
    """Squeeze force and opening of a two-finger gripper instance.

    Input ports:
        generalized_contact_forces (n): the plant's
            ``get_generalized_contact_forces_output_port(gripper_instance)``, N.
        state (2n): the plant's ``get_state_output_port(gripper_instance)``, m, m/s.

    Output ports:
        finger_force (1): the smaller of the fingers' contact force magnitudes
            along their axes, N (both fingers must press for a squeeze).
        finger_width (1): the opening, the sum of the finger positions, m.
    """

    def __init__(self, plant, gripper_instance):
        super().__init__()
        nq = plant.num_positions(gripper_instance)
        nv = plant.num_velocities(gripper_instance)
        if nq < 1 or nq != nv:
            raise HandoverError(
                f"model instance {plant.GetModelInstanceName(gripper_instance)!r} is not a "
                "welded finger gripper (it needs one prismatic joint per finger)"
            )
        self._nq = nq
        self._forces = self.DeclareVectorInputPort("generalized_contact_forces", nv)
        self._fstate = self.DeclareVectorInputPort("state", nq + nv)
        self.DeclareVectorOutputPort("finger_force", 1, self._calc_force)
        self.DeclareVectorOutputPort("finger_width", 1, self._calc_width)

    def _calc_force(self, context, output):
        output.SetAtIndex(0, float(np.min(np.abs(self._forces.Eval(context)))))

    def _calc_width(self, context, output):
        output.SetAtIndex(0, float(np.sum(self._fstate.Eval(context)[: self._nq])))


def AddGripperCommand(
    builder, plant, gripper_instance, open_positions, closed_positions, name=None, **kwargs
) -> GripperCommand:
    """Add a :class:`GripperCommand` wired to the plant's desired-state input of the gripper."""
    system = builder.AddNamedSystem(
        name or f"{plant.GetModelInstanceName(gripper_instance)}_command",
        GripperCommand(open_positions, closed_positions, **kwargs))
    builder.Connect(system.GetOutputPort("desired_state"),
                    plant.get_desired_state_input_port(gripper_instance))
    return system


def AddFingerSensor(builder, plant, gripper_instance, name=None) -> FingerSensor:
    """Add a :class:`FingerSensor` wired to the plant's contact forces and state of the gripper."""
    system = builder.AddNamedSystem(
        name or f"{plant.GetModelInstanceName(gripper_instance)}_fingers",
        FingerSensor(plant, gripper_instance))
    builder.Connect(plant.get_generalized_contact_forces_output_port(gripper_instance),
                    system.GetInputPort("generalized_contact_forces"))
    builder.Connect(plant.get_state_output_port(gripper_instance), system.GetInputPort("state"))
    return system
