"""The giver's coordination of its release logic with what it sees of the receiver."""

from __future__ import annotations

from pydrake.systems.framework import LeafSystem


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


def AddGiverCoordinator(builder, name: str = "giver_coordinator") -> GiverCoordinator:
    """Add a :class:`GiverCoordinator` (ports left to the caller) and return it."""
    system = builder.AddSystem(GiverCoordinator())
    system.set_name(name)
    return system
