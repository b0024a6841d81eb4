"""Keyboard and gamepad teleoperators of the chopstick robot (cheap to import: no device drivers)."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.teleoperators.config import TeleoperatorConfig


@dataclass(kw_only=True)
class EEDeltaTeleopConfig(TeleoperatorConfig):
    # Tip displacement per frame at full stick deflection / per frame a key is held (m):
    # 1 mm at 100 Hz is 0.1 m/s.
    step_m: float = 0.001
    # Opening change per frame while the open/close control is held (rad).
    opening_step: float = 0.004

    def __post_init__(self):
        if self.step_m <= 0 or self.opening_step <= 0:
            raise ValueError(f"step_m and opening_step must be > 0, got {self.step_m}, {self.opening_step}")


@TeleoperatorConfig.register_subclass("chopsticks_keyboard")
@dataclass(kw_only=True)
class ChopsticksKeyboardTeleopConfig(EEDeltaTeleopConfig):
    pass


@TeleoperatorConfig.register_subclass("chopsticks_gamepad")
@dataclass(kw_only=True)
class ChopsticksGamepadTeleopConfig(EEDeltaTeleopConfig):
    # Read the gamepad with hidapi instead of pygame (LeRobot's GamepadTeleopConfig option).
    hidapi_fallback: bool = False
