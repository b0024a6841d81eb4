"""Noise injection on standard gymnasium MuJoCo tasks (paper Fig. 5): experts, BC, paired t-test."""

from lerobot_chopsticks.noise_gym.experiment import run_noise_experiment

__all__ = ["run_noise_experiment"]
