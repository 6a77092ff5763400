# Table 2, case 2 (mixed target): the giver targets the receiver's hand, the receiver goes
# to a known exchange site irrespective of the giver. The site is the exchange pose of a
# run of the moving preset (the giver's hand frame at the joint grasp), as in the paper.
name: mixed
description: "Table 2 case 2: giver -> receiver's hand, receiver -> final exchange site"
target_case: mixed
object: cylinder_300g
receiver:
  behaviour: fixed_site
exchange_site:
  xyz: [0.7398, 0.0093, 0.8240]
  rpy_deg: [91.07, 7.89, 76.78]
duration: 8.0
release:
  # a lower release threshold than the default 0.5 N and a 20 ms debounce keep the giver's
  # overshoot below 0.3 of the weight (README, "The haptic phase")
  zero_crossing_threshold: 0.2
  debounce_time: 0.02
