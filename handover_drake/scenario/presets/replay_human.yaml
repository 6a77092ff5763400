# Section 7's setting: the receiver is a person. A floating hand replays the taker's right
# hand of the KTH handover sample (Khanna et al., RO-MAN 2023; MIT) from frame 200 (the
# person about to reach) up to the recorded grasp, placed so that the recorded grasp lands
# at the exchange site; then it waits there, closes when the robot's hand arrives and
# pulls the object up. The robot moves at 0.7 of the DS speed. The person's path is
# replayed but not their wrist rotation (replay_rotation_scale 0): with the recorded 39°
# turn of the wrist during the reach the robot does not reach the hand (see the report);
# the receiver closes once the robot's hand is within 2 cm.
# The compliant receiver's pull speed and the release threshold keep the load transfer
# within 100-400 ms and the giver's overshoot below 0.3 of the weight (docs/results.md).
name: replay_human
description: "Section 7: the giver hands over to a replayed human receiver (KTH sample)"
target_case: moving
object: cylinder_300g
giver:
  # The giver starts low in front (the hand at (0.58, 0.04, 0.66) m), not beside, as the
  # table presets do: from the side the upright object sweeps into the replayed person's
  # open hand, which arrives on a path of its own, and is knocked out of the grip.
  q0_deg: [43.77, 76.01, -27.41, -111.99, -133.06, 73.75, 22.14]
  speed_scale: 0.7
receiver:
  pull_speed: 0.02
  behaviour: replay
  replay_start_frame: 200
  replay_rotation_scale: 0.0
  reach_tolerance: 0.02
exchange_site:
  xyz: [0.80, 0.0, 0.80]
  rpy_deg: [90.0, 0.0, 90.0]
duration: 8.0
release:
  zero_crossing_threshold: 0.3
