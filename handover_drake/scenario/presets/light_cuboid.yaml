# Figures 12a-14a: moving target, a 0.1 kg cuboid, giver velocity x1.2, receiver x0.7.
# The compliant receiver's pull speed and the release threshold keep the load transfer
# within 100-400 ms and the giver's overshoot below 0.3 of the weight (docs/results.md).
name: light_cuboid
description: "Figs. 12-14 a: 0.1 kg cuboid, giver speed x1.2, receiver x0.7 (moving target)"
target_case: moving
object: cuboid_100g
giver:
  speed_scale: 1.2
receiver:
  pull_speed: 0.015
  pull_distance: 0.04
  behaviour: arm_ds
  speed_scale: 0.7
duration: 10.0
release:
  zero_crossing_threshold: 0.1
  debounce_time: 0.02
