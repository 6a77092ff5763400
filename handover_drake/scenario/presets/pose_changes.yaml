# Figure 18: the receiver's hand (a floating hand, as a person's) changes its position and
# orientation three times after the robot has started its approach; the giver keeps
# targeting the hand and hands over at the last pose.
# The slow pull and the low release threshold keep the load transfer within 100-400 ms
# and the giver's overshoot below 0.3 of the weight (docs/results.md). The
# hand closes only once the object has stayed in it for 0.2 s: a person does not close
# while still moving to a new pose (closing during the last change grabbed the object
# off-centre and the giver's overshoot reached 0.42 of the weight).
name: pose_changes
description: "Fig. 18: the receiver changes its hand pose three times mid-approach"
target_case: moving
object: cylinder_300g
receiver:
  pull_speed: 0.015
  dwell_time: 0.2
  behaviour: scripted
  # Start facing the giver (turned 10°), then: sideways and twisted, up and tilted, back
  # toward the giver with a roll of the hand.
  scripted_times: [0.0, 0.5, 1.0, 1.5]
  scripted_poses:
    - {xyz: [0.80, -0.10, 1.00], rpy_deg: [90.0, 0.0, -80.0]}
    - {xyz: [0.85, 0.05, 1.00], rpy_deg: [90.0, 0.0, -115.0]}
    - {xyz: [0.85, 0.05, 1.10], rpy_deg: [75.0, 0.0, -100.0]}
    - {xyz: [0.80, 0.05, 1.08], rpy_deg: [90.0, -15.0, -90.0]}
duration: 10.0
release:
  zero_crossing_threshold: 0.15
