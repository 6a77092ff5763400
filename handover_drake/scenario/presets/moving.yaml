# Table 2, case 1 (moving target): the giver targets the receiver's hand and the receiver
# targets the giver's hand, both through the learned DS; the exchange site is not told to
# either of them. Cylinder of 0.3 kg (radius 4.4 cm, height 22 cm).
# The compliant receiver's pull speed and the release threshold keep the load transfer
# within 100-400 ms and the giver's overshoot below 0.3 of the weight (README).
name: moving
description: "Table 2 case 1: both hands target each other (moving target), 0.3 kg cylinder"
target_case: moving
object: cylinder_300g
receiver:
  behaviour: arm_ds
duration: 8.0
release:
  # 0.2 N keeps the giver's overshoot below 0.3 of the weight with the receiver's
  # two-speed finger closing (measured 0.25 W; 0.30 W at 0.3 N)
  zero_crossing_threshold: 0.2
