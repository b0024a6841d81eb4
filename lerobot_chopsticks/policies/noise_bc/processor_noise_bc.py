"""Pre- and post-processors of ``noise_bc``: the frame pair of :mod:`lerobot_chopsticks.frames`."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline

from lerobot_chopsticks.frames import make_frame_pre_post_processors
from lerobot_chopsticks.policies.noise_bc.configuration_noise_bc import NoiseBCConfig


def make_noise_bc_pre_post_processors(
    config: NoiseBCConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """``dataset_stats`` (the raw dataset's, passed by lerobot-train) are not used: the policy
    normalises in the model with the statistics of the frame-transformed states."""
    return make_frame_pre_post_processors(config)
