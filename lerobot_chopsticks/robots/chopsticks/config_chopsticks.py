"""Configuration of the simulated chopstick robot (``--robot.type=chopsticks``; the real one is
``chopsticks_follower``, with the same observation and action).

Cheap to import: no MuJoCo here; the simulation starts in ``ChopsticksRobot.connect()``.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.robots.config import RobotConfig

from lerobot_chopsticks.env_settings import DEFAULTS
from lerobot_chopsticks.layout import FPS

# Optional action key (not an action feature, so never recorded): a truthy value asks the sim
# backend to reset the scene, the way a person re-places the object between physical episodes.
SCENE_RESET = "scene.reset"


@RobotConfig.register_subclass("chopsticks")
@dataclass
class ChopsticksRobotConfig(RobotConfig):
    # Control rate: each send_action advances the simulation by 1/fps s, so a loop paced at this fps
    # (lerobot-record/-replay/-teleoperate's --fps or --dataset.fps) runs the sim in real time.
    fps: int = FPS
    # Passed to ChopsticksEnv (its defaults, lerobot_chopsticks.env_settings).
    task: str = DEFAULTS.task
    placement: str = DEFAULTS.placement
    model_error: float = DEFAULTS.model_error
    model_error_seed: int = DEFAULTS.model_error_seed
    actuation_noise: float = DEFAULTS.actuation_noise
    # Seed of the scene at connect(); the k-th scene reset after it uses seed + k. None: a random seed.
    seed: int | None = 0
    # Place the object here at connect() instead of by the seed (e.g. to replay a recorded placement).
    object_xy: tuple[float, float] | None = None
    # MuJoCo camera rendered as the "top" image observation; None: no image.
    camera: str | None = None
    camera_width: int = DEFAULTS.width
    camera_height: int = DEFAULTS.height
    # Open MuJoCo's interactive viewer on the simulation, updated every control step (needs a display).
    viewer: bool = False
    # Recording: close each saved episode in files of its own, so a killed lerobot-record keeps the
    # episodes it saved (LeRobot's default keeps them in one open file; docs/DATA.md).
    episode_files: bool = False

    def __post_init__(self):
        super().__post_init__()
        if self.fps <= 0 or FPS % self.fps:
            raise ValueError(f"robot.fps must divide the simulation's {FPS} Hz control rate, got {self.fps}")
