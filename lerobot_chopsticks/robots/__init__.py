"""Robot types; importing their ``config_*`` modules registers the RobotConfigs ``chopsticks`` (the
simulation) and ``chopsticks_follower`` (the real robot)."""

from lerobot_chopsticks.robots.chopsticks import config_chopsticks  # noqa: F401
from lerobot_chopsticks.robots.chopsticks_follower import config_chopsticks_follower  # noqa: F401
