"""lerobot-chopsticks: the chopstick robot of Ke et al. (ICRA 2021) as a LeRobot plugin.

Importing this package registers, cheaply (config classes only; no MuJoCo model, no torch
network, no network access, no files written):
- policies ``noise_bc``, ``knn``, ``bc_knn_ensemble``, ``chopsticks_expert`` (PreTrainedConfig),
- env ``chopsticks`` (EnvConfig) and its gymnasium id ``lerobot_chopsticks/ChopsticksPick-v0``,
- robot ``chopsticks`` (RobotConfig) and the teleoperators (TeleoperatorConfig).
"""

import gymnasium as gym

from lerobot_chopsticks import envs, policies, robots, teleoperators  # noqa: F401  (registration)
from lerobot_chopsticks.envs import GYM_ID

__version__ = "0.1.0"

if GYM_ID not in gym.registry:
    gym.register(id=GYM_ID, entry_point="lerobot_chopsticks.sim.env:ChopsticksEnv")
