"""The env's defaults have one definition (lerobot_chopsticks.env_settings) that the others read."""

import dataclasses
import inspect

from lerobot_chopsticks.env_settings import DEFAULTS
from lerobot_chopsticks.envs import ChopsticksEnvConfig
from lerobot_chopsticks.layout import FPS
from lerobot_chopsticks.robots.chopsticks.config_chopsticks import ChopsticksRobotConfig
from lerobot_chopsticks.sim.env import ChopsticksEnv


def test_the_env_the_envconfig_and_the_robot_config_share_the_defaults():
    env = {k: p.default for k, p in inspect.signature(ChopsticksEnv).parameters.items()}
    settings = dataclasses.asdict(DEFAULTS)
    assert {k: env[k] for k in settings} == settings
    # The EnvConfig passes its fields as the env's keyword arguments; its placement is the grid.
    gym_kwargs = ChopsticksEnvConfig().gym_kwargs
    assert {k: gym_kwargs[k] for k in settings} == settings | {"placement": "grid"}
    assert ChopsticksEnvConfig().fps == FPS
    robot = ChopsticksRobotConfig()
    for name in ("task", "placement", "model_error", "model_error_seed", "actuation_noise"):
        assert getattr(robot, name) == settings[name], name
    assert (robot.camera_width, robot.camera_height) == (DEFAULTS.width, DEFAULTS.height)
