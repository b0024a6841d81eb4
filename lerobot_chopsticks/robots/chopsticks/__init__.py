from .config_chopsticks import ChopsticksRobotConfig

__all__ = ["ChopsticksRobotConfig"]
