"""Logs of runs in formats other tools read: MCAP files for Foxglove, ``ros2 bag`` and
PlotJuggler (:mod:`handover_drake.logs.mcap_writer`) and pose topics read back from MCAP
recordings (:mod:`handover_drake.logs.mcap_reader`).

Arrays in, arrays out: this layer knows nothing of Drake diagrams; the scenario and the
hardware code fill a :class:`~handover_drake.logs.mcap_writer.RunRecord` from their logs.
"""

from handover_drake.logs.mcap_reader import (
    PoseTrack,
    TopicInfo,
    read_messages,
    read_pose_topic,
    topics,
)
from handover_drake.logs.mcap_writer import TOPICS, RunRecord, write_run_mcap
