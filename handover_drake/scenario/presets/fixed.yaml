# Table 2, case 3 (fixed target): both hands go to the known exchange site (the exchange
# pose of a run of the moving preset).
name: fixed
description: "Table 2 case 3: both hands go to the final exchange site"
target_case: fixed
object: cylinder_300g
receiver:
  behaviour: fixed_site
exchange_site:
  xyz: [0.746, 0.016, 0.816]
  rpy_deg: [90.92, 8.18, 76.32]
duration: 8.0
