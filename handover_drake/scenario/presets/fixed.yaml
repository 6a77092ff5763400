# Table 2, case 3 (fixed target): both hands go to the known exchange site (the exchange
# pose of a run of the moving preset).
# The compliant receiver's pull speed and the release threshold keep the load transfer
# within 100-400 ms and the giver's overshoot below 0.3 of the weight (docs/results.md).
name: fixed
description: "Table 2 case 3: both hands go to the final exchange site"
target_case: fixed
object: cylinder_300g
receiver:
  # 0.04 m/s as in moving: with the receiver's demonstration reach 0.03 m/s gave a
  # transfer of 0.43 s (overshoot 0.35 W)
  pull_speed: 0.04
  behaviour: fixed_site
  # the reach of the default model's demonstrations (docs/design-decisions.md)
  site_reach: minimum_jerk
  # with 2 cm the giver's hand passes the still-moving receiver's at 2.2 cm in case 2
  reach_tolerance: 0.025
exchange_site:
  xyz: [0.7398, 0.0093, 0.8240]
  rpy_deg: [91.07, 7.89, 76.78]
duration: 8.0
release:
  zero_crossing_threshold: 0.2
