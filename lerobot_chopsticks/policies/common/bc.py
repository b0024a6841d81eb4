"""The BC core of ``noise_bc`` and ``bc_knn_ensemble``: settings, network, loss and noise injection.

The network normalises its input itself with the mean / std of the training states in the policy's
frame (buffers, saved with the weights): the rotation loss needs the raw unit quaternions of the
action, the noise's scale is that same std, and the ensemble feeds the raw state to its k-NN too.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import Tensor, nn
from torch.nn.functional import normalize

from lerobot_chopsticks.layout import ACTION_DIM, OPENING, POS, QUAT, STATE_DIM, STATE_NAMES
from lerobot_chopsticks.noise import inject_state_noise
from lerobot_chopsticks.policies.common.mlp import build_mlp
from lerobot_chopsticks.policies.common.settings import BCSettings

MIN_STD = 1e-6  # state dimensions with less spread than this are centred but not scaled


def rotation_difference(q1: Tensor, q2: Tensor) -> Tensor:
    """1 - <q1, q2>^2 = sin^2(angle / 2) between quaternions (..., 4), normalised first; q ~ -q."""
    dot = (normalize(q1, dim=-1) * normalize(q2, dim=-1)).sum(-1)
    return 1.0 - dot.square()


def pose_loss(
    pred: Tensor, target: Tensor, position_weight: float, rotation_weight: float, opening_weight: float
) -> tuple[Tensor, dict[str, float]]:
    """The weighted BC loss over a batch of poses (B, 8) and its three parts (for logging)."""
    position = (pred[:, POS] - target[:, POS]).square().sum(-1).mean()
    rotation = rotation_difference(pred[:, QUAT], target[:, QUAT]).mean()
    opening = (pred[:, OPENING] - target[:, OPENING]).square().mean()
    loss = position_weight * position + rotation_weight * rotation + opening_weight * opening
    parts = {"position_mse": position.item(), "rotation_diff": rotation.item(), "opening_mse": opening.item()}
    return loss, parts


def noise_scales(settings: BCSettings) -> Tensor:
    """(11,) float: each state dimension's noise std in units of ``noise_eta * sigma_hat``: 0 for
    the dimensions outside ``noise_dims``, ``opening_noise_eta / noise_eta`` for the opening."""
    names = settings.noise_dims
    scales = torch.tensor([float(names is None or name in names) for name in STATE_NAMES])
    if settings.opening_noise_eta is not None and scales[OPENING] > 0:
        scales[OPENING] = settings.opening_noise_eta / settings.noise_eta
    return scales


# With ``residual_pose`` the MLP's unit output moves the target this far from the state's pose:
# a few times the expert's lead (~4 mm) and turn per step, so the last layer starts near zero.
RESIDUAL_POSITION_SCALE = 0.01  # m
RESIDUAL_QUAT_SCALE = 0.1


class BCNetwork(nn.Module):
    """State (B, 11) in the policy's frame -> normalised -> MLP -> pose (B, 8) with a unit quaternion.

    ``residual_pose``: the MLP gives the target's position and quaternion relative to the state's
    (see :class:`BCSettings`); the opening is always absolute.
    """

    def __init__(self, hidden_dims: list[int], residual_pose: bool = False):
        super().__init__()
        self.residual_pose = residual_pose
        # NaN until set from a dataset or loaded from a checkpoint (checked before use).
        self.register_buffer("state_mean", torch.full((STATE_DIM,), float("nan")))
        self.register_buffer("state_std", torch.full((STATE_DIM,), float("nan")))
        self.mlp = build_mlp(STATE_DIM, ACTION_DIM, hidden_dims)
        self._stats_checked = False  # the check costs more than the network at batch 1

    def set_state_stats(self, stats: dict[str, np.ndarray]) -> None:
        self.state_mean.copy_(torch.as_tensor(stats["mean"], dtype=torch.float32))
        self.state_std.copy_(torch.as_tensor(stats["std"], dtype=torch.float32))
        self._stats_checked = False

    def _load_from_state_dict(self, *args: Any, **kwargs: Any) -> None:
        self._stats_checked = False
        super()._load_from_state_dict(*args, **kwargs)

    def check_state_stats(self) -> None:
        if self._stats_checked:
            return
        if not (torch.isfinite(self.state_mean).all() and torch.isfinite(self.state_std).all()):
            raise RuntimeError(
                "the BC network has no state statistics: build the policy from a dataset "
                "(make_policy(cfg, ds_meta=...)) or load a trained checkpoint (from_pretrained)"
            )
        self._stats_checked = True

    def check_loaded(self) -> None:
        """Raise ValueError naming the first non-finite value of the (loaded) state statistics."""
        for name in ("state_mean", "state_std"):
            values = getattr(self, name)
            bad = torch.nonzero(~torch.isfinite(values)).flatten()
            if bad.numel():
                dim = int(bad[0])
                raise ValueError(
                    f"network.{name}[{STATE_NAMES[dim]}] is {float(values[dim])}; the state statistics must be finite"
                )

    def forward(self, state: Tensor) -> Tensor:
        return self.pose_from_output(state, self.mlp(self.normalise(state)))

    def normalise(self, state: Tensor) -> Tensor:
        """The MLP's input: the state standardised by the dataset's statistics."""
        scale = torch.where(self.state_std > MIN_STD, self.state_std, torch.ones_like(self.state_std))
        return (state - self.state_mean) / scale

    def pose_from_output(self, state: Tensor, out: Tensor) -> Tensor:
        """The target pose from the MLP's output (relative to ``state``'s pose with ``residual_pose``)."""
        position, quat = out[:, POS], out[:, QUAT]
        if self.residual_pose:
            position = state[:, POS] + RESIDUAL_POSITION_SCALE * position
            quat = state[:, QUAT] + RESIDUAL_QUAT_SCALE * quat
        return torch.cat([position, normalize(quat, dim=-1), out[:, OPENING : OPENING + 1]], dim=-1)


def bc_loss(
    network: BCNetwork,
    settings: BCSettings,
    noise_scales: Tensor,
    state: Tensor,
    action: Tensor,
    add_noise: bool,
) -> tuple[Tensor, dict[str, float]]:
    """The BC loss of a batch, with the paper's noise injection on the states if ``add_noise``."""
    network.check_state_stats()
    if add_noise:
        state, _ = inject_state_noise(
            state, network.state_std, settings.noise_eta, settings.noise_fraction, dims=noise_scales
        )
    return pose_loss(
        network(state), action, settings.position_weight, settings.rotation_weight, settings.opening_weight
    )
