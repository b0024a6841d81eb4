"""What the simulated robot and the software teleoperators share as LeRobot devices."""

from __future__ import annotations

from lerobot_chopsticks.layout import action_hw_features


class NothingToCalibrate:
    """Mixin (put before ``Robot``/``Teleoperator``): no calibration, no motor configuration."""

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """Nothing to do: there are no motors to calibrate."""

    def configure(self) -> None:
        """Nothing to do: there are no motors to configure."""


class PoseTargetTeleop(NothingToCalibrate):
    """Mixin (put before ``Teleoperator``): emits the robot's 8 target-pose values, takes no feedback."""

    @property
    def action_features(self) -> dict:
        return action_hw_features()

    @property
    def feedback_features(self) -> dict:
        return {}

    def send_feedback(self, feedback: dict) -> None:
        """Nothing to do: no haptics or display."""
