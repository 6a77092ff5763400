"""The giver's controllers on a real (or mock) robot over LCM.

- :mod:`~handover_drake.hardware.station`: the LCM hardware station (robot status and
  commands, gripper, motion capture) and the controller diagram built on it;
- :mod:`~handover_drake.hardware.mock_robot`: a Drake simulation of the arm, gripper, object
  and person speaking the same messages;
- :mod:`~handover_drake.hardware.mock_mocap`: a recorded hand played on the mocap channel;
- :mod:`~handover_drake.hardware.calibration`: the mocap-to-robot calibration.
"""
