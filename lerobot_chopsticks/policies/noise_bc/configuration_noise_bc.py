"""Config of ``noise_bc``: behaviour cloning with state-noise injection (paper Sec. II-B, Appendix B)."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import PreTrainedConfig

from lerobot_chopsticks.policies.common.settings import BCSettings
from lerobot_chopsticks.policies.config_base import FramePolicyConfig


@PreTrainedConfig.register_subclass("noise_bc")
@dataclass
class NoiseBCConfig(FramePolicyConfig, BCSettings):
    """A 64 x 32 ReLU network from the 11-D state to the 8-D target pose; see :class:`BCSettings`."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.check_bc_settings()
