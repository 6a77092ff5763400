# An unreliable receiver: it reaches the giver's hand and closes its fingers on the object
# but never pulls. The giver's wrist keeps carrying the load, so it must never let go:
# after the transfer time-out it keeps the object and stays, its camera still seeing the
# receiver's hand on it (it would retract with the object once that hand left).
name: unreliable_receiver
description: "The receiver closes but never pulls: no release, no drop"
target_case: moving
object: cylinder_300g
receiver:
  behaviour: arm_ds
  pulls: false
release:
  timeout: 1.5
duration: 6.0
