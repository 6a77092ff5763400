# Figures 12a-14a: moving target, a 0.1 kg cuboid, giver velocity x1.2, receiver x0.7.
name: light_cuboid
description: "Figs. 12-14 a: 0.1 kg cuboid, giver speed x1.2, receiver x0.7 (moving target)"
target_case: moving
object: cuboid_100g
giver:
  speed_scale: 1.2
receiver:
  behaviour: arm_ds
  speed_scale: 0.7
duration: 8.0
