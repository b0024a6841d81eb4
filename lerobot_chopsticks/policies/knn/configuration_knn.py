"""Config of ``knn``: k-nearest-neighbour imitation over the demonstration frames (paper Appendix B)."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import PreTrainedConfig

from lerobot_chopsticks.policies.common.settings import KnnSettings
from lerobot_chopsticks.policies.config_base import FramePolicyConfig


@PreTrainedConfig.register_subclass("knn")
@dataclass
class KnnConfig(FramePolicyConfig, KnnSettings):
    """k-NN policy; ``lerobot-train`` builds its index (see ``modeling_knn``); see :class:`KnnSettings`.

    ``optimizer_lr`` is unused: LeRobot's training loop needs an optimizer, which has nothing to do.
    """

    def __post_init__(self) -> None:
        super().__post_init__()
        self.check_knn_settings()
