"""The mock motion capture: a recorded human hand played on the mocap channel.

The shipped KTH excerpt's taker's right hand (or another recording with ``t``, ``taker_p``,
``taker_Q``, ``giver_p``; an MCAP recording's pose topic is played as recorded instead) is
placed in the world as the simulation's replayed receiver is
(:func:`~handover_drake.scenario.builder.replay_poses`: cut at its recorded grasp, its grasp
at the scenario's exchange site), expressed in the paper's hand frame H, and published in
the *mocap's own frame* M: ``X_MH = (X_WB · X_BM)⁻¹ · X_WH`` with the calibration's X_BM, at
the recording's rate (120 Hz for the KTH data), then held at its last (grasp) pose.
"""

from __future__ import annotations

import time

import numpy as np

from handover_drake import geometry as geo
from handover_drake.errors import DataError
from handover_drake.hardware import channels as ch
from handover_drake.hardware.systems import make_mocap_frame
from handover_drake.logs import read_pose_topic
from handover_drake.scenario.frames import (
    GIVER_HAND_IN_GRASP,
    RECEIVER_HAND_IN_GRASP,
    grasp_offset,
    pose_from_config,
)
from handover_drake.scenario.receiver_controller import replay_poses
from handover_drake.systems.poses import pose_from_vector, pose_vector

#: Publishing rate of the mock mocap (the KTH recording's frame rate), Hz.
MOCAP_RATE = 120.0


def replay_hand_poses(scenario, recording=None):
    """``(t, p, Q)``: the receiver's hand frame H in the world along the recording."""
    s = scenario
    X_W_site_hand = pose_from_config(s.exchange_site.xyz, s.exchange_site.rpy_deg)
    X_W_exchange = X_W_site_hand @ GIVER_HAND_IN_GRASP.inverse() @ grasp_offset(
        s.grasp_separation)
    X_WG = pose_from_config(s.giver.base_xyz, s.giver.base_rpy_deg)
    X_WR = pose_from_config(s.receiver.base_xyz, s.receiver.base_rpy_deg)
    t, p, Q = replay_poses(
        recording or s.receiver.replay_file or None, X_W_exchange,
        X_WR.translation() - X_WG.translation(), s.receiver.replay_start_frame,
        s.receiver.replay_rotation_scale,
    )
    X_GH = RECEIVER_HAND_IN_GRASP
    hands = [pose_vector(pose_from_vector(np.concatenate([pi, qi])) @ X_GH)
             for pi, qi in zip(p, Q, strict=True)]
    H = np.array(hands)
    return t / max(s.receiver.replay_speed, 1e-9), H[:, :3], H[:, 3:]


#: The hand pose topic played from an MCAP recording unless another is named.
DEFAULT_MCAP_TOPIC = "/receiver/hand_pose"
#: Frames an MCAP recording's poses may be in: the world (converted through the calibration
#: into the mocap frame) or the mocap frame itself (published as recorded).
RECORDING_FRAMES = ("world", "mocap")


def is_mcap(path) -> bool:
    return path is not None and str(path).lower().endswith(".mcap")


def mcap_hand_poses(scenario, calibration, path, topic: str = DEFAULT_MCAP_TOPIC,
                    frame: str | None = None):
    """``(t, p, Q)``: the hand poses of ``topic`` of an MCAP recording, in the world, played
    as recorded (times from its first message). ``frame`` says what frame the poses are in,
    ``world`` or ``mocap``; by default the topic's own frame id, which must then be one of
    them."""
    track = read_pose_topic(path, topic)
    frame = frame or track.frame_id
    if frame not in RECORDING_FRAMES:
        raise DataError(
            f"{path}: the poses of {topic!r} are in frame {track.frame_id!r}; the mock mocap "
            "plays poses in the world (converted into the mocap frame through the calibration) "
            "or in the mocap frame (as they are): give --recording-frame world or mocap")
    Q = geo.as_unit_quaternions(track.Q, f"{path} {topic} quaternion")
    if frame == "mocap":
        X_WM = pose_from_config(scenario.giver.base_xyz,
                                   scenario.giver.base_rpy_deg) @ calibration.X_BM
        H = np.array([pose_vector(X_WM @ pose_from_vector(np.concatenate([pi, qi])))
                      for pi, qi in zip(track.p, Q, strict=True)])
        return track.t, H[:, :3], H[:, 3:]
    return track.t, track.p, Q


class MocapPlayer:
    """Frames of a recorded hand in the mocap frame, by time since the start of playing.

    ``recording``: an ``.npz`` of both hands (placed at the scenario's exchange site, see
    :func:`replay_hand_poses`) or an ``.mcap`` file whose pose ``topic`` is played as recorded
    (:func:`mcap_hand_poses`, ``recording_frame`` the poses' frame). ``dropouts`` is a list of
    ``(start_s, duration_s)`` during which no frame is published (a person walking out of the
    tracked volume) — for tests of the watchdog.
    """

    def __init__(self, scenario, calibration, recording=None, dropouts=(),
                 topic: str = DEFAULT_MCAP_TOPIC, recording_frame: str | None = None):
        if is_mcap(recording):
            self.t, self.p, self.Q = mcap_hand_poses(scenario, calibration, recording, topic,
                                                     recording_frame)
        else:
            self.t, self.p, self.Q = replay_hand_poses(scenario, recording)
        X_WB = pose_from_config(scenario.giver.base_xyz, scenario.giver.base_rpy_deg)
        self._X_MW = (X_WB @ calibration.X_BM).inverse()
        self.body = calibration.hand_body
        self.dropouts = [(float(a), float(b)) for a, b in dropouts]
        self.frame_number = 0

    def hand_in_mocap(self, t: float):
        """X_MH at ``t`` s (held at the first and the last recorded pose)."""
        i = int(np.clip(np.searchsorted(self.t, t), 0, self.t.size - 1))
        return self._X_MW @ pose_from_vector(np.concatenate([self.p[i], self.Q[i]]))

    def frame(self, t: float, utime: int):
        """The mocap frame message at ``t`` s, or ``None`` inside a dropout."""
        if any(a <= t < a + d for a, d in self.dropouts):
            return None
        self.frame_number += 1
        return make_mocap_frame(utime, self.frame_number,
                                {self.body: (self.hand_in_mocap(t), True)})

    def publish(self, lcm, t: float, utime: int) -> bool:
        msg = self.frame(t, utime)
        if msg is None:
            return False
        lcm.Publish(ch.MOCAP, msg.encode())
        return True


def run_mock_mocap(lcm, player: MocapPlayer, duration: float | None = None,
                   rate: float = MOCAP_RATE, should_stop=lambda: False) -> int:
    """Publish frames at ``rate`` Hz in real time for ``duration`` s (None: until told to
    stop); returns the number of frames published."""
    start = time.monotonic()
    k, sent = 0, 0
    while not should_stop():
        t = k / rate
        if duration is not None and t > duration:
            break
        delay = start + t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        sent += player.publish(lcm, t, int(time.time() * 1e6))
        k += 1
    return sent
