"""``--robot.type=chopsticks_follower``: the real robot on Dynamixel servos (docs/ROBOT.md)."""

from .config_chopsticks_follower import ChopsticksFollowerConfig, DynamixelServo

__all__ = ["ChopsticksFollowerConfig", "DynamixelServo"]
