"""LCM channel names (those of Drake's iiwa and WSG drivers, plus the mocap channel)."""

#: ``lcmt_iiwa_status``, robot -> controller, 200 Hz.
IIWA_STATUS = "IIWA_STATUS"
#: ``lcmt_iiwa_command``, controller -> robot (position mode), one per status.
IIWA_COMMAND = "IIWA_COMMAND"
#: ``lcmt_schunk_wsg_command``, controller -> gripper (target width, force limit).
WSG_COMMAND = "SCHUNK_WSG_COMMAND"
#: ``lcmt_schunk_wsg_status``, gripper -> controller (width, speed, force).
WSG_STATUS = "SCHUNK_WSG_STATUS"
#: ``handover_lcm.mocap_frame_t``, motion capture -> controller (and the mock robot's person).
MOCAP = "HANDOVER_MOCAP"
#: ``lcmt_force_torque``, an optional wrist F/T sensor -> controller.
WRIST_FT = "HANDOVER_WRIST_FT"

#: The default LCM URL: UDP multicast on this host only (ttl=0).
DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
