"""Teleoperator types; importing the ``config_*`` modules registers their TeleoperatorConfigs."""

from lerobot_chopsticks.teleoperators.ee_delta import config_ee_delta  # noqa: F401
from lerobot_chopsticks.teleoperators.natnet import config_natnet  # noqa: F401
from lerobot_chopsticks.teleoperators.pose_stream import config_pose_stream  # noqa: F401
