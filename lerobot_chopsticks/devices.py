"""What the robots and the software teleoperators share as LeRobot devices."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from lerobot_chopsticks.layout import ACTION_NAMES, action_hw_features


def pose_target(device: object, action: Mapping[str, float], ignored: Iterable[str]) -> np.ndarray:
    """The 8 target-pose values of a robot's ``action``, in ``ACTION_NAMES`` order.

    ``ignored``: the other keys the robot accepts, its observed values among them (LeRobot's rollout
    sends an observation back as the action to return the robot to its start pose). A missing or
    unknown key raises ``ValueError`` naming them.
    """
    ignored = set(ignored) - set(ACTION_NAMES)
    unknown = set(action) - set(ACTION_NAMES) - ignored
    missing = [name for name in ACTION_NAMES if name not in action]
    if unknown or missing:
        raise ValueError(
            f"{device}: action must have the keys {list(ACTION_NAMES)} (optionally {sorted(ignored)}, which "
            f"are ignored or handled apart); missing {missing}, unknown {sorted(unknown)}"
        )
    return np.array([float(action[name]) for name in ACTION_NAMES])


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
