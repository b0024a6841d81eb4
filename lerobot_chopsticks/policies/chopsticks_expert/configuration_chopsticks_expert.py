"""Config of ``chopsticks_expert``: the scripted expert as a LeRobot policy (no weights)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, NormalizationMode, PolicyFeature, PreTrainedConfig
from lerobot.optim import AdamWConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_chopsticks.layout import ACTION_DIM, STATE_DIM


@PreTrainedConfig.register_subclass("chopsticks_expert")
@dataclass
class ChopsticksExpertConfig(PreTrainedConfig):
    """``lerobot-eval --policy.type=chopsticks_expert --env.type=chopsticks`` gives the Expert row.

    ``task``: the object (cube, ball20, ball14); None reads it from the batch's task string,
    which LeRobot's eval loop fills from the env. ``style_seed``: None uses the mean style in
    every episode; an integer draws a new seeded style at every ``reset()``, as in the
    demonstrations.
    """

    task: str | None = None
    style_seed: int | None = None
    device: str | None = "cpu"
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "STATE": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
            "VISUAL": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.input_features:
            self.input_features = {OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(STATE_DIM,))}
        if not self.output_features:
            self.output_features = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,))}

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(lr=0.0)  # nothing to train

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        state = self.input_features.get(OBS_STATE)
        if state is None or tuple(state.shape) != (STATE_DIM,):
            raise ValueError(f"chopsticks_expert needs '{OBS_STATE}' of shape ({STATE_DIM},), got {state}")
