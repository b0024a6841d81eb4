"""Processors of ``chopsticks_expert``: batching and device moves only (it reads raw states)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_chopsticks.policies.chopsticks_expert.configuration_chopsticks_expert import (
    ChopsticksExpertConfig,
)


def make_chopsticks_expert_pre_post_processors(
    config: ChopsticksExpertConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
