"""The chopsticks env's defaults, in one place (cheap to import: no MuJoCo, no LeRobot).

``ChopsticksEnv`` (sim/env.py), its LeRobot ``ChopsticksEnvConfig`` (envs/), the robot's config
(robots/chopsticks/) and the evaluation (reproduce/evaluate.py) take their defaults from
``DEFAULTS``. Two differ on purpose and say so where they do: the EnvConfig's placement is the
evaluation grid, and the robot renders no camera unless asked.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot_chopsticks.layout import CAMERA


@dataclass(frozen=True)
class EnvSettings:
    task: str = "cube"
    placement: str = "random"  # "random" on the plate, or "grid": cell seed mod 25
    model_error: float = 1.0  # scale of the believed kinematic model's error (0: exact)
    model_error_seed: int = 0  # which simulated robot
    actuation_noise: float = 2e-4  # rad, std of the joint-target noise
    episode_length: int = 1500  # steps at 100 Hz: the paper's 15 s
    obs_type: str = "state"  # or "pixels_state"
    camera: str = CAMERA
    width: int = 320  # rendered image (px)
    height: int = 240
    video_fps: int = 25  # Hz of new frames in render()'s videos (divides the 100 Hz control rate)


DEFAULTS = EnvSettings()
