# Figures 12b-14b: moving target, a 1 kg cylinder, giver velocity x1.2, receiver x0.5.
# The compliant receiver's pull speed and the release threshold keep the load transfer
# within 100-400 ms and the giver's overshoot below 0.3 of the weight (docs/results.md).
name: heavy_cylinder
description: "Figs. 12-14 b: 1 kg cylinder, giver speed x1.2, receiver x0.5 (moving target)"
target_case: moving
object: cylinder_1kg
giver:
  speed_scale: 1.2
receiver:
  pull_speed: 0.15
  behaviour: arm_ds
  speed_scale: 0.5
duration: 8.0
