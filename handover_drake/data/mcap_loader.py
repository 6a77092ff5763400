"""Demonstrations from MCAP recordings (the ``mcap`` format of
:func:`~handover_drake.data.loaders.load_demonstrations`).

One demonstration per ``.mcap`` file (``path`` is a file or a folder of them): the
demonstrating hand is the pose topic ``topic`` (default ``/giver/hand_pose``, as a run's
``run.mcap`` has it); its target is either the pose topic ``target_topic`` (the giver's target
pose per sample) or the receiver's hand ``receiver_topic`` (default ``/receiver/hand_pose``),
turned into the target as for the ``kth`` and ``csv`` formats
(:func:`~handover_drake.data.demonstration.giver_target_pose`, with ``target_offset``). The
target's samples are interpolated at the hand's times (positions linearly, quaternions
normalised-linearly, held before its first and after its last sample). Pose topics and their
schemas: :mod:`handover_drake.logs.mcap_reader`; times are the messages' log times.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from handover_drake.data.demonstration import Demonstration, giver_target_pose
from handover_drake.errors import DataError
from handover_drake.geometry import make_sign_continuous
from handover_drake.logs import read_pose_topic

DEFAULT_HAND_TOPIC = "/giver/hand_pose"
DEFAULT_RECEIVER_TOPIC = "/receiver/hand_pose"


def mcap_files(path) -> list[Path]:
    """``path`` itself if it is a file, else its ``*.mcap`` files sorted by name."""
    path = Path(path)
    if path.is_file():
        return [path]
    files = sorted(f for f in path.glob("*.mcap") if f.is_file())
    if not files:
        raise DataError(f"{path}: no MCAP recordings (*.mcap) in this folder")
    return files


def _at(ns, track):
    """The poses of ``track`` at log times ``ns`` (see the module docstring)."""
    t, tt = (ns - ns[0]) * 1e-9, (track.log_time_ns - ns[0]) * 1e-9
    p = np.column_stack([np.interp(t, tt, track.p[:, k]) for k in range(3)])
    Q = make_sign_continuous(track.Q)
    Q = np.column_stack([np.interp(t, tt, Q[:, k]) for k in range(4)])
    return p, Q / np.linalg.norm(Q, axis=1, keepdims=True)


def load_mcap(path, *, topic: str = DEFAULT_HAND_TOPIC, target_topic: str | None = None,
              receiver_topic: str | None = None, target_offset=(0.0, 0.0, 0.0)):
    """MCAP recordings, one demonstration per file; see the module docstring."""
    if target_topic is not None and receiver_topic is not None:
        raise DataError("give a target topic or a receiver topic, not both")
    if target_topic is None and receiver_topic is None:
        receiver_topic = DEFAULT_RECEIVER_TOPIC
    demos = []
    for f in mcap_files(path):
        hand = read_pose_topic(f, topic)
        other = read_pose_topic(f, target_topic or receiver_topic)
        for name, track in ((topic, hand), (target_topic or receiver_topic, other)):
            if track.frame_id != hand.frame_id:
                raise DataError(f"{f}: {topic!r} is in frame {hand.frame_id!r} but {name!r} "
                                f"in {track.frame_id!r}; both must be in one frame")
        p_o, Q_o = _at(hand.log_time_ns, other)
        if receiver_topic is not None:
            p_d, Q_d = giver_target_pose(p_o, Q_o, target_offset)
        else:
            p_d, Q_d = p_o, Q_o
        demos.append(Demonstration(
            t=hand.t, p=hand.p, Q=hand.Q, target_p=p_d, target_Q=Q_d,
            source=f"{f} ({topic})",
            meta={"format": "mcap", "frame_id": hand.frame_id, "target_topic": target_topic,
                  "receiver_topic": receiver_topic,
                  **({"receiver_p": p_o, "receiver_Q": Q_o} if receiver_topic else {})},
        ))
    return demos
