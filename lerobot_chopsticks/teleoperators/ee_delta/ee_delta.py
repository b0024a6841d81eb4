"""Keyboard and gamepad teleoperation of the chopstick robot by end-effector deltas.

Each wraps LeRobot's own device teleoperator (``keyboard_ee``: arrows and shifts move the tips,
ctrl keys close/open, 'r' resets the scene; ``gamepad``: sticks move, the gripper buttons
close/open, X resets the scene) and turns its deltas into the absolute 8-D pose targets the
robot takes, with :class:`DeltaToPoseTarget`. The target starts at the simulation's home pose,
since ``lerobot-record`` gives teleoperators no observation. A scene reset sends the robot's
``scene.reset`` key and returns the target home. The device libraries (pynput, pygame) are
LeRobot's optional extras.
"""

from __future__ import annotations

from abc import abstractmethod

from lerobot.lerobot_types import RobotAction
from lerobot.processor import TransitionKey, create_transition
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.teleoperators.utils import TeleopEvents
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_chopsticks.devices import PoseTargetTeleop
from lerobot_chopsticks.layout import home_pose
from lerobot_chopsticks.robots.chopsticks.config_chopsticks import SCENE_RESET

from .config_ee_delta import (
    ChopsticksGamepadTeleopConfig,
    ChopsticksKeyboardTeleopConfig,
    EEDeltaTeleopConfig,
)
from .delta_to_pose import DeltaToPoseTarget


class EEDeltaTeleop(PoseTargetTeleop, Teleoperator):
    """LeRobot's delta device (built by ``_make_device``) + integration into pose targets."""

    def __init__(self, config: EEDeltaTeleopConfig):
        super().__init__(config)
        self.config = config
        self.device: Teleoperator | None = None
        self.to_pose = DeltaToPoseTarget(
            step_m=config.step_m, opening_step=config.opening_step, start_pose=home_pose().tolist()
        )

    @abstractmethod
    def _make_device(self) -> Teleoperator:
        """LeRobot's delta teleoperator for this device, not yet connected."""

    @property
    def is_connected(self) -> bool:
        return self.device is not None and self.device.is_connected

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        self.device = self._make_device()
        self.device.connect()
        self.to_pose.reset()

    @check_if_not_connected
    def get_action(self) -> RobotAction:
        deltas = self.device.get_action()
        events = self.device.get_teleop_events()
        if events.get(TeleopEvents.RERECORD_EPISODE):
            self.to_pose.reset()
            deltas = {"delta_x": 0.0, "delta_y": 0.0, "delta_z": 0.0}
            return {**self._integrate(deltas), SCENE_RESET: True}
        return self._integrate(deltas)

    def _integrate(self, deltas: RobotAction) -> RobotAction:
        return self.to_pose(create_transition(action=dict(deltas)))[TransitionKey.ACTION]

    def disconnect(self) -> None:
        if self.device is not None:
            self.device.disconnect()
            self.device = None


class ChopsticksKeyboardTeleop(EEDeltaTeleop):
    config_class = ChopsticksKeyboardTeleopConfig
    name = "chopsticks_keyboard"

    def _make_device(self) -> Teleoperator:
        from lerobot.teleoperators.keyboard import KeyboardEndEffectorTeleopConfig

        from .held_keys import HeldKeysKeyboardTeleop  # imports pynput, which opens the display

        return HeldKeysKeyboardTeleop(
            KeyboardEndEffectorTeleopConfig(
                id=self.id, calibration_dir=self.calibration_dir, use_gripper=True
            )
        )


class ChopsticksGamepadTeleop(EEDeltaTeleop):
    config_class = ChopsticksGamepadTeleopConfig
    name = "chopsticks_gamepad"

    def _make_device(self) -> Teleoperator:
        from lerobot.teleoperators.gamepad import GamepadTeleop, GamepadTeleopConfig

        return GamepadTeleop(
            GamepadTeleopConfig(
                id=self.id,
                calibration_dir=self.calibration_dir,
                use_gripper=True,
                hidapi_fallback=self.config.hidapi_fallback,
            )
        )
