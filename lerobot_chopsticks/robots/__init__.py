"""Robot types; importing ``config_chopsticks`` registers the ``chopsticks`` RobotConfig."""

from lerobot_chopsticks.robots.chopsticks import config_chopsticks  # noqa: F401
