"""Noise injection on gymnasium MuJoCo tasks (paper Fig. 5): CS285 and analytic experts, BC, paired t-test."""

from lerobot_chopsticks.noise_gym.experiment import PRESETS, TASKS, run_noise_experiment

__all__ = ["PRESETS", "TASKS", "run_noise_experiment"]
