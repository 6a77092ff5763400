"""The giver's coordination of its release logic with its own joint-grasp cue."""

from __future__ import annotations

from pydrake.systems.framework import LeafSystem


class GiverCoordinator(LeafSystem):
    """Combines the release logic's commands with the giver's own joint-grasp cue.

    - ``speed_scale`` = the release logic's ``motion_scale``: the giver keeps following its
      DS through the transfer and decelerates after release (Fig. 16).
    - ``retract`` = the release logic's ``retract``, except while the giver still grips an
      object and still sees the receiver's hand on it (its joint-grasp cue, a timed-out
      transfer): it then stays rather than tear the object out of the receiver's hand,
      and retracts with the object once the receiver's hand has left.

    Input ports:
        motion_scale (1), retract (1), grip (1): from the release logic.
        joint_grasp (1): the giver's joint-grasp cue (``JointGraspDetection``).

    Output ports:
        speed_scale (1): in [0, 1], for the giver's DS.
        retract (1): 1 = go back to the initial configuration, for the giver's IK.
    """

    def __init__(self):
        super().__init__()
        self._inputs = {
            name: self.DeclareVectorInputPort(name, 1)
            for name in ("motion_scale", "retract", "grip", "joint_grasp")
        }
        self.DeclareVectorOutputPort("speed_scale", 1, self._calc_speed)
        self.DeclareVectorOutputPort("retract", 1, self._calc_retract)

    def _value(self, context, name) -> float:
        return float(self._inputs[name].Eval(context)[0])

    def _calc_speed(self, context, output):
        m = self._value(context, "motion_scale")
        output.SetAtIndex(0, min(max(m, 0.0), 1.0))

    def _calc_retract(self, context, output):
        both_hold = self._value(context, "grip") >= 0.5 and (
            self._value(context, "joint_grasp") >= 0.5
        )
        retract = self._value(context, "retract") >= 0.5 and not both_hold
        output.SetAtIndex(0, 1.0 if retract else 0.0)


def AddGiverCoordinator(builder, name: str = "giver_coordinator") -> GiverCoordinator:
    """Add a :class:`GiverCoordinator` (ports left to the caller) and return it."""
    system = builder.AddNamedSystem(name, GiverCoordinator())
    return system


class ScaleProduct(LeafSystem):
    """The product of two scale factors (e.g. the coordinator's and the watchdog's).

    Input ports: a (1), b (1). Output ports: product (1).
    """

    def __init__(self):
        super().__init__()
        self._a = self.DeclareVectorInputPort("a", 1)
        self._b = self.DeclareVectorInputPort("b", 1)
        self.DeclareVectorOutputPort("product", 1, self._calc)

    def _calc(self, context, output):
        output.SetAtIndex(0, float(self._a.Eval(context)[0]) * float(self._b.Eval(context)[0]))
