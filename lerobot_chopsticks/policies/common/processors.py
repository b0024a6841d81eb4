"""The learned policies' processor factory, in the shape LeRobot's factory calls.

LeRobot finds a policy's processors by name, ``make_<type>_pre_post_processors`` in the module
``processor_<type>`` beside its ``configuration_<type>``, so each of ``noise_bc``, ``knn`` and
``bc_knn_ensemble`` keeps that module, and binds the name to this one function.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline

from lerobot_chopsticks.frames import make_frame_pre_post_processors
from lerobot_chopsticks.policies.config_base import FramePolicyConfig


def make_frame_policy_processors(
    config: FramePolicyConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """``dataset_stats`` (the raw dataset's, passed by lerobot-train) are not used: the policy
    normalises in the model with the statistics of the frame-transformed states."""
    return make_frame_pre_post_processors(config)
