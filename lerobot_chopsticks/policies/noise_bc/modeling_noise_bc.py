"""``noise_bc``: an MLP from the state to the target pose, trained with synthetic corrective labels.

The network, its loss and the noise injection are the common core's
(:mod:`lerobot_chopsticks.policies.common.bc`), shared with ``bc_knn_ensemble``.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from lerobot_chopsticks.policies.common.bc import BCNetwork, bc_loss, noise_scales
from lerobot_chopsticks.policies.common.checkpoint import CheckedLoad
from lerobot_chopsticks.policies.common.stats import frame_state_stats
from lerobot_chopsticks.policies.noise_bc.configuration_noise_bc import NoiseBCConfig


class NoiseBCPolicy(CheckedLoad, PreTrainedPolicy):
    """Behaviour cloning with noise injection; ``noise_eta = 0`` is plain BC."""

    config_class = NoiseBCConfig
    name = "noise_bc"

    def __init__(self, config: NoiseBCConfig, dataset_meta: Any = None, **kwargs: Any):
        """``dataset_meta`` (given by ``make_policy`` in training) provides the state statistics."""
        super().__init__(config)
        config.validate_features()
        self.network = BCNetwork(config.hidden_dims, config.residual_pose)
        self.register_buffer("noise_scales", noise_scales(config), persistent=False)
        if dataset_meta is not None:
            self.network.set_state_stats(frame_state_stats(dataset_meta, config.frame))

    def check_loaded(self) -> None:
        self.network.check_loaded()

    def get_optim_params(self) -> Any:
        return self.parameters()

    def reset(self) -> None:
        """Stateless between steps."""

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """BC loss; noise only in training mode (the eval-mode loss is that of the clean states)."""
        return bc_loss(
            self.network,
            self.config,
            self.noise_scales,
            batch[OBS_STATE],
            batch[ACTION],
            add_noise=self.training,
        )

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        return self.select_action(batch).unsqueeze(1)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        self.network.check_state_stats()
        return self.network(batch[OBS_STATE])
