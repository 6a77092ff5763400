# Table 2, case 2 (mixed target): the giver targets the receiver's hand, the receiver goes
# to a known exchange site irrespective of the giver. The site is the exchange pose of a
# run of the moving preset (the giver's hand frame at the joint grasp), as in the paper.
name: mixed
description: "Table 2 case 2: giver -> receiver's hand, receiver -> final exchange site"
target_case: mixed
object: cylinder_300g
receiver:
  behaviour: fixed_site
  # the reach of the default model's demonstrations (docs/design-decisions.md)
  site_reach: minimum_jerk
  # with 2 cm the giver's hand passes the still-moving receiver's at 2.2 cm in case 2
  reach_tolerance: 0.025
  # 0.04 m/s as in moving: with the default 0.05 the giver's overshoot was 0.36 W
  pull_speed: 0.04
exchange_site:
  xyz: [0.7398, 0.0093, 0.8240]
  rpy_deg: [91.07, 7.89, 76.78]
duration: 8.0
release:
  # a lower release threshold than the default 0.5 N and a 20 ms debounce keep the giver's
  # overshoot below 0.3 of the weight (docs/results.md)
  zero_crossing_threshold: 0.2
  debounce_time: 0.02
