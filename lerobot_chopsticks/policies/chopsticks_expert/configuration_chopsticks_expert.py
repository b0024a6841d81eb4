"""Config of ``chopsticks_expert``: the scripted expert as a LeRobot policy (no weights)."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import FeatureType, PolicyFeature, PreTrainedConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_chopsticks.layout import ACTION_DIM, STATE_DIM
from lerobot_chopsticks.policies.config_base import LayoutPolicyConfig


@PreTrainedConfig.register_subclass("chopsticks_expert")
@dataclass
class ChopsticksExpertConfig(LayoutPolicyConfig):
    """``lerobot-eval --policy.type=chopsticks_expert --env.type=chopsticks`` gives the Expert row.

    ``task``: the object (cube, ball20, ball14); None reads it from the batch's task string,
    which LeRobot's eval loop fills from the env. ``style_seed``: None uses the mean style in
    every episode; an integer draws a new seeded style at every ``reset()``, as in the
    demonstrations. Nothing to train.
    """

    task: str | None = None
    style_seed: int | None = None
    device: str | None = "cpu"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.input_features:
            self.input_features = {OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(STATE_DIM,))}
        if not self.output_features:
            self.output_features = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,))}
