"""The scripted expert (:mod:`lerobot_chopsticks.sim.expert`) behind LeRobot's policy interface."""

from __future__ import annotations

import numpy as np
import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import OBS_STATE

from lerobot_chopsticks.objects import object_of_task
from lerobot_chopsticks.policies.chopsticks_expert.configuration_chopsticks_expert import (
    ChopsticksExpertConfig,
)
from lerobot_chopsticks.sim.expert import ScriptedExpert


class ChopsticksExpertPolicy(PreTrainedPolicy):
    """One :class:`ScriptedExpert` per batch row; stateless apart from the experts' pauses."""

    config_class = ChopsticksExpertConfig
    name = "chopsticks_expert"

    def __init__(self, config: ChopsticksExpertConfig, **kwargs):
        super().__init__(config)
        self.config = config
        self._experts: list[ScriptedExpert] = []
        self._episodes = 0
        # PreTrainedPolicy code asks parameters() for the device and dtype.
        self.register_buffer("_device_anchor", torch.zeros(1), persistent=False)

    def get_optim_params(self) -> dict:
        return {}

    def reset(self) -> None:
        self._experts = []

    def _style_seed(self) -> int | None:
        if self.config.style_seed is None:
            return None
        self._episodes += 1
        return self.config.style_seed + self._episodes

    def _make_experts(self, batch: dict, n: int) -> list[ScriptedExpert]:
        if self.config.task is not None:
            tasks = [self.config.task] * n
        else:
            descriptions = batch.get("task")
            if descriptions is None:
                raise ValueError("chopsticks_expert: set --policy.task or provide the batch's 'task' strings")
            tasks = [object_of_task(d) for d in descriptions]
        return [ScriptedExpert(task, seed=self._style_seed()) for task in tasks]

    @torch.no_grad()
    def select_action(self, batch: dict[str, torch.Tensor], **kwargs) -> torch.Tensor:
        states = batch[OBS_STATE].detach().cpu().double().numpy()
        if len(self._experts) != len(states):
            self._experts = self._make_experts(batch, len(states))
        actions = np.stack([expert.act(state) for expert, state in zip(self._experts, states, strict=True)])
        return torch.from_numpy(actions).to(batch[OBS_STATE].device, torch.float32)

    def predict_action_chunk(self, batch: dict[str, torch.Tensor], **kwargs) -> torch.Tensor:
        return self.select_action(batch).unsqueeze(1)

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        raise NotImplementedError("chopsticks_expert is scripted: there is nothing to train")
