"""Env types; importing the configuration module registers the EnvConfig ``chopsticks``."""

from lerobot_chopsticks.envs.configuration_chopsticks import GYM_ID, ChopsticksEnvConfig

__all__ = ["GYM_ID", "ChopsticksEnvConfig"]
