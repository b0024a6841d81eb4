"""Configuration of the real chopstick robot (``--robot.type=chopsticks_follower``); cheap to import.

The arm's servos are Dynamixel X-series on one bus (LeRobot's ``DynamixelMotorsBus``), one per
joint of the robot's MJCF, named after it; the object's position comes from motion capture
(:mod:`lerobot_chopsticks.tracking`). Observation and action are the simulation's and the
datasets' (:mod:`lerobot_chopsticks.layout`), so real and simulated episodes share one schema.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lerobot.cameras import CameraConfig
from lerobot.robots.config import RobotConfig

from lerobot_chopsticks.layout import ARM_JOINTS, OPENING_JOINT
from lerobot_chopsticks.tracking.config_natnet import NatNetConfig


@dataclass
class DynamixelServo:
    id: int
    model: str
    # 1: the joint angle grows with the servo's position; -1: the servo is mounted the other way.
    direction: int = 1


def default_servos() -> dict[str, DynamixelServo]:
    """Strong servos at the shoulder, lighter ones towards the sticks (the IDs as set by
    ``lerobot-setup-motors``)."""
    models = ("xm540-w270", "xm540-w270", "xm430-w350", "xm430-w350", "xl430-w250", "xl430-w250")
    servos = {
        joint: DynamixelServo(i + 1, model)
        for i, (joint, model) in enumerate(zip(ARM_JOINTS, models, strict=True))
    }
    servos[OPENING_JOINT] = DynamixelServo(len(ARM_JOINTS) + 1, "xl330-m288")
    return servos


@RobotConfig.register_subclass("chopsticks_follower")
@dataclass(kw_only=True)
class ChopsticksFollowerConfig(RobotConfig):
    # The servo bus's serial port (lerobot-find-port), e.g. /dev/ttyUSB0.
    port: str
    # One servo per joint of the MJCF, named after the joint.
    motors: dict[str, DynamixelServo] = field(default_factory=default_servos)
    # The arm's own MJCF (its joints named as ARM_JOINTS + OPENING_JOINT, a site "tip");
    # None: the simulated robot's (lerobot_chopsticks/sim/assets/chopsticks_robot.xml).
    mjcf: Path | None = None
    # Safety: a target further than this from a joint's present angle (rad) is cut to it, per
    # send_action (at 100 Hz, 0.05 rad is 5 rad/s), so no target makes the arm jump.
    max_joint_step: float = 0.05
    # Without a send_action for this long (s), the arm holds where it is: the next target is
    # approached from the present angles again (at most max_joint_step per action).
    hold_after_s: float = 0.1
    disable_torque_on_disconnect: bool = True
    # Where the object's position comes from: the motion-capture rigid body ``object_body`` of the
    # NatNet stream ``tracking`` (its pivot at the object's centre). Without tracking, or while the
    # body is not tracked, the object position is observed as NaN (never a made-up position).
    tracking: NatNetConfig | None = None
    object_body: str = "object"
    cameras: dict[str, CameraConfig] = field(default_factory=dict)

    def __post_init__(self):
        super().__post_init__()
        expected = [*ARM_JOINTS, OPENING_JOINT]
        if sorted(self.motors) != sorted(expected):
            raise ValueError(
                f"robot.motors must name one servo per joint {expected}, got {sorted(self.motors)}"
            )
        if bad := [j for j, s in self.motors.items() if s.direction not in (1, -1)]:
            raise ValueError(f"robot.motors: direction must be 1 or -1 ({', '.join(bad)})")
        if len({s.id for s in self.motors.values()}) != len(self.motors):
            raise ValueError(
                f"robot.motors: the servo IDs must differ, got {[s.id for s in self.motors.values()]}"
            )
        if not self.max_joint_step > 0:
            raise ValueError(f"robot.max_joint_step must be > 0 rad, got {self.max_joint_step}")
        if not self.hold_after_s > 0:
            raise ValueError(f"robot.hold_after_s must be > 0 s, got {self.hold_after_s}")
