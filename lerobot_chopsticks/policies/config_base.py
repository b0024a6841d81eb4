"""What the chopsticks policy configs share: the layout's features, no history, Adam; and the frame.

:class:`LayoutPolicyConfig` is the base of every chopsticks policy config, :class:`FramePolicyConfig`
that of the learned ones (``noise_bc``, ``knn``, ``bc_knn_ensemble``), which run in the robot or the
object frame of :mod:`lerobot_chopsticks.frames`.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_chopsticks.frames import check_frame
from lerobot_chopsticks.layout import ACTION_DIM, STATE_DIM


@dataclass
class LayoutPolicyConfig(PreTrainedConfig):
    """A policy from the 11-D state to the 8-D target pose (not a policy type itself).

    The processors do not normalise (IDENTITY): the learned policies normalise inside the
    model, the scripted expert reads raw states.
    """

    optimizer_lr: float = 1e-3

    @property
    def normalization_mapping(self) -> dict[str, NormalizationMode]:
        return {"STATE": NormalizationMode.IDENTITY, "ACTION": NormalizationMode.IDENTITY}

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.optimizer_lr)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        """The policies need the 11-D state and the 8-D action of :mod:`lerobot_chopsticks.layout`."""
        for key, features, dim in (
            (OBS_STATE, self.input_features, STATE_DIM),
            (ACTION, self.output_features, ACTION_DIM),
        ):
            feature = (features or {}).get(key)
            if feature is None or tuple(feature.shape) != (dim,):
                found = None if feature is None else tuple(feature.shape)
                raise ValueError(
                    f"policy {self.type!r} needs the feature {key!r} of shape ({dim},), got {found}"
                )


@dataclass
class FramePolicyConfig(LayoutPolicyConfig):
    """What the learned policies' configs share (not a policy type itself).

    ``frame``: "robot" or "object" (see :mod:`lerobot_chopsticks.frames`). The policies normalise
    inside the model with the statistics of the frame-transformed states
    (:func:`lerobot_chopsticks.policies.common.stats.frame_state_stats`).
    """

    frame: str = "robot"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_frame(self.frame)
