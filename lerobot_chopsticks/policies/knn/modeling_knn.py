"""``knn``: k-nearest-neighbour imitation over every demonstration frame (paper Sec. II-C, Appendix B).

"Training" is indexing, in one pass over the data: in training mode ``forward`` queues the batch's
frames (state in the policy's frame, action, frame and episode index) that are not indexed yet, so
``lerobot-train`` needs ``--steps`` >= ceil(training frames / batch size) (one epoch of LeRobot's
shuffling-without-replacement sampler); further steps change nothing. Saving (``save_pretrained``,
every lerobot-train checkpoint) merges the queue into the index buffers, which go into
``model.safetensors``.

The index, its features, distance and k-d tree, and the inference-time state history are the
common core's (:mod:`lerobot_chopsticks.policies.common.knn`), shared with ``bc_knn_ensemble``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor, nn

from lerobot_chopsticks.policies.common.checkpoint import CheckedLoad
from lerobot_chopsticks.policies.common.knn import (
    EPISODE_INDEX_KEY,
    FRAME_INDEX_KEY,
    KnnIndex,
    StateHistory,
    pose_features,
)
from lerobot_chopsticks.policies.knn.configuration_knn import KnnConfig


class KnnPolicy(CheckedLoad, PreTrainedPolicy):
    """k-NN over the demonstration frames, in the robot or the object frame."""

    config_class = KnnConfig
    name = "knn"

    def __init__(self, config: KnnConfig, **kwargs: Any):
        super().__init__(config)
        config.validate_features()
        self.index = KnnIndex(config)
        self.history = StateHistory(config.n_history)
        # LeRobot's training loop needs a parameter to optimise and a loss to backpropagate;
        # the k-NN learns nothing, so the loss is 0 * this.
        self.train_anchor = nn.Parameter(torch.zeros(()))

    def check_loaded(self) -> None:
        self.index.check_loaded()

    def get_optim_params(self) -> Any:
        return [self.train_anchor]

    def reset(self) -> None:
        self.history.reset()

    def act(self, history: Tensor) -> Tensor:
        """The k-NN action (B, 8) for state histories (B, n_history, 11) in the policy's frame."""
        dist, rows = self.index.query(pose_features(history.cpu().numpy(), self.config), self.config.k)
        return self.index.vote(dist, rows)

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """Index the batch. Training mode only: there is no held-out loss, as the k-NN's input history
        comes from the index, which holds no held-out frames."""
        if not self.training:
            raise NotImplementedError(
                "knn has no held-out loss (set eval_steps=0); evaluate it with lerobot-eval"
            )
        self.index.add(batch[OBS_STATE], batch[ACTION], batch[FRAME_INDEX_KEY], batch[EPISODE_INDEX_KEY])
        return 0.0 * self.train_anchor, {}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        return self.select_action(batch).unsqueeze(1)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        return self.act(self.history.push(batch[OBS_STATE]))

    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        self.index.finalize()
        super()._save_pretrained(save_directory, state_dict=state_dict)
