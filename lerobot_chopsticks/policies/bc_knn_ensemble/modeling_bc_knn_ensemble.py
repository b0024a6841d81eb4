"""``bc_knn_ensemble``: the paper's "decision tree" between BC and k-NN (Sec. II-C, Appendix B).

Its BC part is ``noise_bc``'s network, loss and noise injection, its k-NN part ``knn``'s index,
features and vote: both from the common core (``policies/common/``), which the two policies use too. One ``lerobot-train`` run builds it: every step trains the
BC network on the batch (with noise) and indexes the batch's frames it has not seen (so the run
needs at least one epoch); before every checkpoint the index is finalised and ``alpha`` calibrated
on it (unless fixed). :meth:`BCKnnEnsemblePolicy.from_agents` builds the same policy from a trained
``noise_bc`` and a ``knn`` agent instead (what the reproduction pipeline does).

At inference ``last_used_knn`` says, per environment, whether the last action came from the k-NN;
the evaluation side records it step by step (:class:`lerobot_chopsticks.reproduce.evaluate.KnnTrace`).
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from lerobot_chopsticks.frames import state_from_object_frame
from lerobot_chopsticks.layout import OPENING, POS
from lerobot_chopsticks.policies.bc_knn_ensemble.configuration_bc_knn_ensemble import BCKnnEnsembleConfig
from lerobot_chopsticks.policies.common.bc import BCNetwork, bc_loss, noise_scales
from lerobot_chopsticks.policies.common.checkpoint import CheckedLoad
from lerobot_chopsticks.policies.common.knn import (
    EPISODE_INDEX_KEY,
    FRAME_INDEX_KEY,
    KnnIndex,
    StateHistory,
    pose_features,
)
from lerobot_chopsticks.policies.common.settings import BCSettings, KnnSettings
from lerobot_chopsticks.policies.common.stats import frame_state_stats

logger = logging.getLogger(__name__)

CALIBRATION_QUERIES = 5000  # held-out frames whose neighbour distances calibrate alpha


def held_still(poses: np.ndarray, metres: float, radians: float, axis: int = 0) -> np.ndarray:
    """Whether poses (..., 4: tip xyz, opening) stay, along ``axis``, with the tip within ``metres``
    and the opening within ``radians``: the ``stall`` switch's test (also run on demonstrations)."""
    span = poses.max(axis) - poses.min(axis)
    return (np.linalg.norm(span[..., :3], axis=-1) < metres) & (span[..., 3] < radians)


def stall_pose(states: np.ndarray) -> np.ndarray:
    """The part of states (..., 11) the stall test watches: tip xyz and opening (..., 4)."""
    return np.concatenate([states[..., POS], states[..., OPENING, None]], -1)


class StallLatch:
    """Per environment, whether its pose has stalled since ``reset``: the tip within ``metres`` and
    the opening within ``radians`` over ``steps`` consecutive robot-frame states (once stalled,
    stays so)."""

    def __init__(self, steps: int, metres: float, radians: float):
        self.metres, self.radians = metres, radians
        self.window: deque[np.ndarray] = deque(maxlen=steps)
        self.stalled: np.ndarray | None = None

    def reset(self) -> None:
        self.window.clear()
        self.stalled = None

    def push(self, states: Tensor) -> np.ndarray:
        """Record states (B, 11); the (B,) stalled flags, this step included."""
        pose = stall_pose(states.detach().cpu().numpy())
        self.window.append(pose)
        if self.stalled is None:
            self.stalled = np.zeros(len(pose), dtype=bool)
        if len(self.window) == self.window.maxlen:
            self.stalled |= held_still(np.stack(self.window), self.metres, self.radians)  # (steps, B, 4)
        return self.stalled.copy()


class BCKnnEnsemblePolicy(CheckedLoad, PreTrainedPolicy):
    """BC where the state is close to the demonstrations, k-NN where it has drifted away (or,
    with ``config.switch``, where the two parts disagree, or the k-NN until it stalls)."""

    config_class = BCKnnEnsembleConfig
    name = "bc_knn_ensemble"

    def __init__(self, config: BCKnnEnsembleConfig, dataset_meta: Any = None, **kwargs: Any):
        """``dataset_meta`` (given by ``make_policy`` in training) provides the BC's state statistics."""
        super().__init__(config)
        config.validate_features()
        self.network = BCNetwork(config.bc.hidden_dims, config.bc.residual_pose)
        self.register_buffer("noise_scales", noise_scales(config.bc), persistent=False)
        self.index = KnnIndex(config.knn)
        self.register_buffer("calibrated_alpha", torch.tensor(float("nan"), dtype=torch.float64))
        self.history = StateHistory(config.knn.n_history)
        self.stall = StallLatch(config.stall_steps, config.stall_m, config.stall_rad)
        self.last_used_knn: np.ndarray | None = None  # (B,) bool: the last action's source per env
        if dataset_meta is not None:
            self.network.set_state_stats(frame_state_stats(dataset_meta, config.frame))

    @classmethod
    def from_agents(
        cls, config: BCKnnEnsembleConfig, bc: PreTrainedPolicy, knn: PreTrainedPolicy
    ) -> BCKnnEnsemblePolicy:
        """The ensemble of a trained ``noise_bc`` agent and a ``knn`` one: copies of ``bc``'s network
        and ``knn``'s index, the features ``bc``'s, ``alpha`` calibrated as after lerobot-train.

        ``config`` must describe both agents (frame, BC and k-NN settings): then this is the policy
        that ``lerobot-train`` of ``config`` makes with the seed and data of ``bc`` (the same BC
        training and frames), without training the BC a second time.
        """
        wrong = [
            f"{part}.{f.name}: {getattr(ours, f.name)!r}, the agent's {getattr(agent.config, f.name)!r}"
            for part, ours, agent, settings in (
                ("bc", config.bc, bc, BCSettings),
                ("knn", config.knn, knn, KnnSettings),
            )
            for f in fields(settings)
            if getattr(ours, f.name) != getattr(agent.config, f.name)
        ] + [
            f"frame: {config.frame!r}, the {agent.name} agent's {agent.config.frame!r}"
            for agent in (bc, knn)
            if agent.config.frame != config.frame
        ]
        if wrong:
            raise ValueError("the ensemble's config does not describe its agents: " + "; ".join(wrong))
        config = replace(
            config, input_features=bc.config.input_features, output_features=bc.config.output_features
        )
        ensemble = cls(config)
        ensemble.network.load_state_dict(bc.network.state_dict())
        knn.index.finalize()
        ensemble.index.load_state_dict(knn.index.state_dict())
        return ensemble

    def check_loaded(self) -> None:
        self.network.check_loaded()
        self.index.check_loaded()

    def get_optim_params(self) -> Any:
        return self.network.parameters()

    def prepare(self) -> None:
        """Finalise the index and, if it changed and ``alpha`` is not fixed, calibrate ``alpha`` on it."""
        changed = self.index.finalize()
        if self.config.alpha is None and (changed or not math.isfinite(self.calibrated_alpha.item())):
            try:
                distances = self.index.held_out_distances(
                    self.config.knn.k, self.config.alpha_holdout_fraction, CALIBRATION_QUERIES
                )
            except ValueError as error:
                raise ValueError(f"cannot calibrate alpha ({error}): set policy.alpha") from error
            self.calibrated_alpha.fill_(float(np.quantile(distances, self.config.alpha_quantile)))
            logger.info(
                "bc_knn_ensemble: alpha = %.4g, the %.3g quantile of %d held-out frames' mean k-NN distance",
                self.calibrated_alpha.item(),
                self.config.alpha_quantile,
                distances.size,
            )

    @property
    def alpha(self) -> float:
        """The threshold in use: the config's, else the calibrated one."""
        return self.config.alpha if self.config.alpha is not None else float(self.calibrated_alpha)

    def act(self, history: Tensor, stalled: np.ndarray | None = None) -> tuple[Tensor, np.ndarray]:
        """Actions (B, 8) and whether each came from the k-NN (B,), for histories (B, n_history, 11)
        and, for the ``stall`` switch, whether each episode has stalled (B,)."""
        dist, rows = self.index.query(
            pose_features(history.cpu().numpy(), self.config.knn), self.config.knn.k
        )
        bc_action, knn_action = self.network(history[:, -1]), self.index.vote(dist, rows)
        far = dist.mean(-1) >= self.alpha
        gap = (bc_action[:, POS] - knn_action[:, POS]).detach().norm(dim=-1).cpu().numpy()
        apart = gap >= self.config.disagreement_m
        if self.config.switch == "stall":
            use_knn = ~stalled
        else:
            use_knn = {"distance": far, "disagreement": apart, "either": far | apart}[self.config.switch]
        mask = torch.from_numpy(use_knn[:, None]).to(history.device)
        return torch.where(mask, knn_action, bc_action), use_knn

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """The BC loss (with noise in training mode); in training mode it also indexes the batch.

        The eval-mode (held-out) loss is the BC part's alone: the k-NN part's input history comes
        from the index, which holds no held-out frames.
        """
        state, action = batch[OBS_STATE], batch[ACTION]
        if self.training:
            self.index.add(state, action, batch[FRAME_INDEX_KEY], batch[EPISODE_INDEX_KEY])
        return bc_loss(
            self.network, self.config.bc, self.noise_scales, state, action, add_noise=self.training
        )

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        return self.select_action(batch).unsqueeze(1)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        self.prepare()
        self.network.check_state_stats()
        state = batch[OBS_STATE]
        stalled = None
        if self.config.switch == "stall":
            # The robot's pose, not the policy's: in the object frame a held object keeps the tip still.
            robot = state_from_object_frame(state) if self.config.frame == "object" else state
            stalled = self.stall.push(robot)
        action, self.last_used_knn = self.act(self.history.push(state), stalled)
        return action

    def reset(self) -> None:
        self.history.reset()
        self.stall.reset()
        self.last_used_knn = None

    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        self.prepare()
        super()._save_pretrained(save_directory, state_dict=state_dict)
