"""``handover-drake live``: the receiver's hand is a pose the user moves in Meshcat.

Six sliders (x, y, z in m; roll, pitch, yaw in degrees, world frame, the paper's hand frame H)
stand in for the motion capture: :class:`SliderMocap` publishes their pose on the mocap
channel, in the mocap frame, exactly as :class:`~handover_drake.hardware.mock_mocap.
MocapPlayer` publishes a recording. The mock robot (whose simulated person follows that hand),
the mock mocap and the hardware controller run in one process over ``memq://``, paced by the
wall clock, with the mock robot drawn in the same Meshcat: the giver adapts while the user
moves the hand, and hands the object over once the hand waits at it.
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from handover_drake.hardware import channels as ch
from handover_drake.hardware.calibration import DEFAULT_CALIBRATION
from handover_drake.hardware.inprocess import start_in_process
from handover_drake.hardware.mock_robot import first_person_hand_pose
from handover_drake.hardware.systems import make_mocap_frame
from handover_drake.scenario.frames import pose_from_config

#: Slider names, ranges and steps: (name, min, max, step).
SLIDERS = (
    ("hand x [m]", -0.5, 1.8, 0.005), ("hand y [m]", -1.0, 1.0, 0.005),
    ("hand z [m]", 0.2, 1.8, 0.005), ("hand roll [deg]", -180.0, 180.0, 1.0),
    ("hand pitch [deg]", -90.0, 90.0, 1.0), ("hand yaw [deg]", -180.0, 180.0, 1.0),
)


class SliderMocap:
    """The receiver's hand pose from Meshcat sliders, published as mocap frames."""

    def __init__(self, meshcat, scenario, calibration, X_WH0: RigidTransform):
        self.meshcat = meshcat
        X_WB = pose_from_config(scenario.giver.base_xyz, scenario.giver.base_rpy_deg)
        self._X_MW = (X_WB @ calibration.X_BM).inverse()
        self.body = calibration.hand_body
        self.frame_number = 0
        rpy = np.degrees(RollPitchYaw(X_WH0.rotation()).vector())
        for (name, lo, hi, step), v in zip(SLIDERS, [*X_WH0.translation(), *rpy], strict=True):
            meshcat.AddSlider(name, lo, hi, step, float(v))

    def set_hand(self, xyz, rpy_deg) -> None:
        """Move the sliders (what a user does in the browser)."""
        for (name, *_), v in zip(SLIDERS, [*xyz, *rpy_deg], strict=True):
            self.meshcat.SetSliderValue(name, float(v))

    def hand_in_world(self) -> RigidTransform:
        v = [self.meshcat.GetSliderValue(name) for name, *_ in SLIDERS]
        return RigidTransform(RollPitchYaw(np.radians(v[3:])), v[:3])

    def publish(self, lcm, t: float, utime: int) -> bool:
        self.frame_number += 1
        msg = make_mocap_frame(utime, self.frame_number,
                               {self.body: (self._X_MW @ self.hand_in_world(), True)})
        lcm.Publish(ch.MOCAP, msg.encode())
        return True


def start_live(scenario, meshcat, calibration=None, model=None):
    """The in-process handover with the slider hand (not yet running)."""
    calibration = calibration or DEFAULT_CALIBRATION
    X_WH0 = first_person_hand_pose(scenario)
    return start_in_process(
        scenario, calibration, model, meshcat=meshcat,
        player_factory=lambda: SliderMocap(meshcat, scenario, calibration, X_WH0),
    )


def run_live(run, duration: float | None, should_stop=lambda: False, chunk: float = 0.05):
    """Advance ``run`` paced by the wall clock (never faster than real time)."""
    start = time.monotonic() - run.loop.time
    while not should_stop():
        t = run.loop.time + chunk
        if duration is not None and t > duration:
            break
        run.advance_to(t)
        delay = start + t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    return run.loop.time
