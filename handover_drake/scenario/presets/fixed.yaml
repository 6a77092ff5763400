# Table 2, case 3 (fixed target): both hands go to the known exchange site (the exchange
# pose of a run of the moving preset).
name: fixed
description: "Table 2 case 3: both hands go to the final exchange site"
target_case: fixed
object: cylinder_300g
receiver:
  behaviour: fixed_site
exchange_site:
  xyz: [0.638, 0.001, 0.774]
  rpy_deg: [89.83, 7.07, 73.88]
duration: 8.0
