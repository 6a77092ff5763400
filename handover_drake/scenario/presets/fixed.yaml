# Table 2, case 3 (fixed target): both hands go to the known exchange site (the exchange
# pose of a run of the moving preset).
name: fixed
description: "Table 2 case 3: both hands go to the final exchange site"
target_case: fixed
object: cylinder_300g
receiver:
  behaviour: fixed_site
exchange_site:
  xyz: [0.745, 0.015, 0.817]
  rpy_deg: [90.94, 8.16, 76.29]
duration: 8.0
