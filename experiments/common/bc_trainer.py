"""The in-memory BC trainer of the research scripts, and its networks as robot-frame policies.

A bare loop over the project's own BC network and loss (``policies/common/bc.py``) on arrays in
memory, with the research options the product's trainer has no use for (phases, sampling weights,
the sticks frame, EMA, other noise scales); every agent of the final tables is trained by
``lerobot-chopsticks train`` / ``lerobot-train``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from lerobot.optim.schedulers import CosineDecayWithWarmupSchedulerConfig
from torch import Tensor
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

from common.demos import PHASES, from_frame, to_frame
from lerobot_chopsticks.layout import ACTION_DIM, QUAT, STATE_DIM
from lerobot_chopsticks.noise import inject_state_noise
from lerobot_chopsticks.policies.common.bc import BCNetwork, noise_scales, pose_loss
from lerobot_chopsticks.policies.common.mlp import build_mlp
from lerobot_chopsticks.policies.common.settings import BCSettings
from lerobot_chopsticks.training.minibatch import epoch_rows, fit, uniform_rows, weighted_rows


def train(
    states: np.ndarray,
    actions: np.ndarray,
    settings: BCSettings,
    frame: str = "object",
    steps: int = 10_000,
    batch: int = 256,
    seed: int = 1000,
    lr: float = 1e-3,
    weights: np.ndarray | None = None,
    noise_scale: str = "std",
    cosine: bool = False,
    grad_clip: float | None = None,
    epoch_sampling: bool = False,
    phases: np.ndarray | None = None,
    ema: float | None = None,
) -> BCNetwork:
    """The project's BC network trained on (states, actions) with its own loss and noise.

    With ``ema`` the network returned is the exponential moving average of the weights along
    training (decay per step), which smooths the step-to-step drift of the constant learning rate.

    Batches are drawn with replacement, or with ``epoch_sampling`` as lerobot-train's
    EpisodeAwareSampler does: a new permutation each epoch, its last short batch kept. With
    ``phases`` (index into ``PHASES`` per frame) the network is a :class:`PhaseBC` given them.
    """
    torch.manual_seed(seed)
    s, a = to_frame(states, actions, frame)
    net = (BCNetwork if phases is None else PhaseBC)(settings.hidden_dims, settings.residual_pose)
    ph = None if phases is None else torch.as_tensor(phases)
    std, mean = s.std(0), s.mean(0)
    net.set_state_stats({"mean": mean.numpy(), "std": std.numpy()})
    dims = noise_scales(settings)
    # sigma_hat of the paper's noise: the std per dimension (the project's reading), the variance
    # (the paper's words), or 1 ("sigma = eta also achieves comparable performance").
    sigma_hat = {"std": std, "var": std.square(), "unit": torch.ones_like(std)}[noise_scale]
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    # --cosine: LeRobot's scheduler as a config's "scheduler" builds it (no warm-up, decay to 0).
    schedule = CosineDecayWithWarmupSchedulerConfig(0, steps, lr, 0.0).build(opt, steps) if cosine else None
    gen = torch.Generator().manual_seed(seed)
    if epoch_sampling:
        batches = epoch_rows(len(s), batch, steps, gen)
    elif weights is None:
        batches = uniform_rows(len(s), batch, steps, gen)
    else:
        batches = weighted_rows(torch.as_tensor(weights, dtype=torch.float64), batch, steps, gen)
    averaged = None if ema is None else AveragedModel(net, multi_avg_fn=get_ema_multi_avg_fn(ema))

    def loss_of(idx: Tensor) -> Tensor:
        state = s[idx]
        if settings.noise_eta > 0:
            state, _ = inject_state_noise(state, sigma_hat, settings.noise_eta, settings.noise_fraction, dims)
        out = net(state) if ph is None else net(state, ph[idx])
        return pose_loss(
            out, a[idx], settings.position_weight, settings.rotation_weight, settings.opening_weight
        )[0]

    net.train()
    fit(
        loss_of,
        opt,
        batches,
        grad_clip,  # lerobot-train clips at AdamConfig.grad_clip_norm (10)
        schedule,
        None if averaged is None else lambda: averaged.update_parameters(net),
    )
    if averaged is not None:
        net.load_state_dict(averaged.module.state_dict())
    net.eval()
    return net


class PhaseBC(BCNetwork):
    """BC given the expert's phase (one-hot) beside the 11-D state: what the state hides of it."""

    def __init__(self, hidden_dims: list[int], residual_pose: bool = False):
        super().__init__(hidden_dims, residual_pose)
        self.mlp = build_mlp(STATE_DIM + len(PHASES), ACTION_DIM, hidden_dims)

    def forward(self, state: Tensor, phase: Tensor) -> Tensor:
        x = torch.cat([self.normalise(state), torch.nn.functional.one_hot(phase, len(PHASES)).float()], -1)
        return self.pose_from_output(state, self.mlp(x))


class Learner:
    """A trained network as a robot-frame policy: state (11,) -> action (8,)."""

    def __init__(self, net: BCNetwork, frame: str):
        self.net, self.frame = net, frame

    def __call__(self, states: np.ndarray) -> np.ndarray:
        states = np.atleast_2d(states)
        with torch.no_grad():
            s, _ = to_frame(states, None, self.frame)
            out = from_frame(self.net(s), states, self.frame)
        return out.numpy().astype(np.float64)


class MeanLearner:
    """Several learners as one policy: the mean of their actions, its quaternion renormalised
    (``rollouts --members N``: tells the members' shared error from each one's own)."""

    def __init__(self, learners: list[Learner]):
        self.learners = learners

    def __call__(self, states: np.ndarray) -> np.ndarray:
        out = np.mean([learner(states) for learner in self.learners], axis=0)
        out[:, QUAT] /= np.linalg.norm(out[:, QUAT], axis=1, keepdims=True)
        return out


def as_policy(nets: list[BCNetwork], frame: str) -> Learner | MeanLearner:
    learners = [Learner(net, frame) for net in nets]
    return learners[0] if len(learners) == 1 else MeanLearner(learners)


def load_net(path: Path, settings: BCSettings) -> BCNetwork:
    net = BCNetwork(settings.hidden_dims, settings.residual_pose)
    net.load_state_dict(torch.load(path))
    return net.eval()


def settings_from(args) -> BCSettings:
    s = BCSettings(noise_eta=args.eta)
    if args.hidden:
        s.hidden_dims = [int(h) for h in args.hidden.split("x")]
    if args.opening_weight is not None:
        s.opening_weight = args.opening_weight
    if args.noise_dims:
        s.noise_dims = args.noise_dims.split(",")
    s.noise_fraction = args.noise_fraction
    s.residual_pose = args.residual
    s.opening_noise_eta = args.opening_eta
    return s
