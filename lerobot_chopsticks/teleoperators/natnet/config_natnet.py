"""NatNet teleoperator config (``--teleop.type=chopsticks_natnet``); cheap to import (no ``natnet``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_chopsticks.tracking.config_natnet import NatNetConfig, normalized_quat


@TeleoperatorConfig.register_subclass("chopsticks_natnet")
@dataclass(kw_only=True)
class NatNetTeleopConfig(TeleoperatorConfig):
    # The stream: --teleop.tracking.server_address=..., .transmission=unicast, .base_translation=[...]
    tracking: NatNetConfig = field(default_factory=NatNetConfig)
    # Motive's rigid-body names of the operator's bottom (fixed, in the hand) and top (moving) sticks.
    body: str = "chopstick_bottom"
    top_body: str = "chopstick_top"
    # Rigid-body-to-tip calibration: the tip frame (x along the bottom stick towards its tip, z normal
    # to the plane the sticks open in, origin at the tip) in the bottom stick's body frame.
    tip_translation: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m
    tip_quaternion: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # w, x, y, z
    # The top stick's direction (towards its tip) in the top stick's body frame.
    top_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    # The angle between the sticks' axes with the tips touching (rad): the opening's zero.
    closed_angle_rad: float = 0.0
    # How long the first get_action() waits for both sticks to be tracked before giving up.
    first_pose_timeout_s: float = 10.0

    def __post_init__(self):
        if self.body == self.top_body:
            raise ValueError(
                f"teleop.body and teleop.top_body must be two rigid bodies, both are {self.body!r}"
            )
        if len(self.tip_translation) != 3:
            raise ValueError(f"teleop.tip_translation must be 3 numbers (m), got {self.tip_translation}")
        normalized_quat(self.tip_quaternion, "teleop.tip_quaternion")
        if len(self.top_axis) != 3 or not np.linalg.norm(self.top_axis) > 0:
            raise ValueError(f"teleop.top_axis must be a non-zero 3-vector, got {self.top_axis}")
        if not self.first_pose_timeout_s > 0:
            raise ValueError(f"teleop.first_pose_timeout_s must be > 0, got {self.first_pose_timeout_s}")
