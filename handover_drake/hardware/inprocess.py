"""The controller, the mock robot and the mock mocap in one process, in lockstep over
``memq://`` (for tests and benchmarks): each command period the mock robot advances (and
publishes its status), the mocap publishes the frames due, the controller runs one cycle."""

from __future__ import annotations

import dataclasses

from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from handover_drake.hardware.calibration import DEFAULT_CALIBRATION
from handover_drake.hardware.mock_mocap import MOCAP_RATE, MocapPlayer
from handover_drake.hardware.mock_robot import build_mock_robot, handover_outcome
from handover_drake.hardware.station import (
    HardwareConfig,
    HardwareControllerLoop,
    build_hardware_controller,
    wait_for_status,
)


@dataclasses.dataclass
class InProcessHandover:
    """The three parts on one ``memq://`` bus, advanced by :meth:`advance_to`."""

    lcm: DrakeLcm
    mock: object
    mock_simulator: Simulator
    player: MocapPlayer
    loop: HardwareControllerLoop
    mocap_enabled: bool = True
    status_enabled: bool = True
    _next_frame: int = 0
    _t: float = 0.0  # robot time of the last cycle

    def _publish_mocap(self, t: float) -> None:
        while self._next_frame / MOCAP_RATE <= t + 1e-9:
            tf = self._next_frame / MOCAP_RATE
            if self.mocap_enabled:
                self.player.publish(self.lcm, tf, int(tf * 1e6))
            self._next_frame += 1

    def advance_to(self, t_end: float, on_step=None) -> None:
        dt = self.loop.controller.station.limiter.time_step
        t = self._t
        while t < t_end - 1e-9:
            t = t + dt
            self._t = t
            if self.status_enabled:  # else: the robot's link is down (no status, no physics)
                self.mock_simulator.AdvanceTo(max(t, self.mock_simulator.get_context().get_time()))
            self._publish_mocap(t)
            self.lcm.HandleSubscriptions(0)
            self.loop.step(t)
            if on_step is not None:
                on_step(self)

    def outcome(self) -> dict:
        return handover_outcome(self.mock, self.mock_simulator.get_context())


def start_in_process(scenario, calibration=DEFAULT_CALIBRATION, model=None,
                     config: HardwareConfig | None = None, dropouts=(), meshcat=None,
                     player_factory=None, mock_ft_channel: str | None = None
                     ) -> InProcessHandover:
    """Build the mock robot, the mocap player and (after the first status) the controller.

    ``player_factory()`` may give another source of mocap frames (an object with
    ``publish(lcm, t, utime)``), e.g. the Meshcat sliders of ``live``; ``meshcat`` draws the
    mock robot. With ``config.ft_channel`` the mock robot publishes its wrist F/T readings
    there and the controller takes the wrist load from them; ``mock_ft_channel`` puts the mock
    sensor on another channel (for a relay between the two).
    """
    lcm = DrakeLcm("memq://")
    config = config or HardwareConfig()
    mock = build_mock_robot(lcm, scenario, calibration, meshcat,
                            config.ft_channel if mock_ft_channel is None else mock_ft_channel,
                            config.X_FS)
    sim = Simulator(mock.diagram)
    mock.set_initial_state(sim.get_mutable_context())
    sim.Initialize()
    player = (player_factory() if player_factory is not None
              else MocapPlayer(scenario, calibration, dropouts=dropouts))
    status = wait_for_status(lcm, timeout=5.0, poll=lambda: sim.AdvanceTo(
        sim.get_context().get_time() + 0.005))
    controller = build_hardware_controller(lcm, scenario, calibration,
                                           status.joint_position_measured, model, config)
    loop = HardwareControllerLoop(lcm, controller)
    run = InProcessHandover(lcm, mock, sim, player, loop)
    # The controller's clock starts at the mock robot's.
    loop.simulator.AdvanceTo(0.0)
    return run
