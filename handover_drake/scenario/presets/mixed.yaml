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
  xyz: [0.7395, 0.0091, 0.8243]
  rpy_deg: [91.12, 7.86, 76.84]
duration: 8.0
release:
  # a lower release threshold than the default 0.5 N keeps the giver's overshoot below
  # 0.3 of the weight (measured 0.26 W; 0.34 W at 0.3 N)
  zero_crossing_threshold: 0.15
