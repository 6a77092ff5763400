# Table 2, case 1 (moving target): the giver targets the receiver's hand and the receiver
# targets the giver's hand, both through the learned DS; the exchange site is not told to
# either of them. Cylinder of 0.3 kg (radius 4.4 cm, height 22 cm).
# The compliant receiver's pull speed and the release threshold keep the load transfer
# within 100-400 ms and the giver's overshoot below 0.3 of the weight (docs/results.md).
name: moving
description: "Table 2 case 1: both hands target each other (moving target), 0.3 kg cylinder"
target_case: moving
object: cylinder_300g
receiver:
  behaviour: arm_ds
  # 0.04 m/s: the release waits for a settled grasp (80 ms), during which the receiver's
  # pull keeps loading the object; at 0.05 m/s the giver's estimate then overshot to
  # 0.34 W (measured 0.21 W here, transfer 0.28 s)
  pull_speed: 0.04
duration: 8.0
release:
  # with the receiver's two-speed finger closing (0.2 N: 0.21 W; 0.3 N: 0.25 W)
  zero_crossing_threshold: 0.2
