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
    history: tuple[int, ...] = (),
    episode: np.ndarray | None = None,
    history_noise: bool = False,
) -> BCNetwork:
    """The project's BC network trained on (states, actions) with its own loss and noise.

    With ``ema`` the network returned is the exponential moving average of the weights along
    training (decay per step), which smooths the step-to-step drift of the constant learning rate.

    Batches are drawn with replacement, or with ``epoch_sampling`` as lerobot-train's
    EpisodeAwareSampler does: a new permutation each epoch, its last short batch kept. With
    ``phases`` (index into ``PHASES`` per frame) the network is a :class:`PhaseBC` given them;
    with ``history`` (lags in steps, and ``episode``, the episode of each frame) a :class:`HistoryBC`,
    whose deltas are clean (the noise shifts the whole recent path) or with ``history_noise`` get
    the noise of each past state drawn on its own.
    """
    torch.manual_seed(seed)
    s, a = to_frame(states, actions, frame)
    if history:
        net = HistoryBC(settings.hidden_dims, settings.residual_pose, history)
        deltas = torch.as_tensor(state_deltas(states, episode, history), dtype=torch.float32)
        net.delta_std.copy_(deltas.std(0).clamp(min=1e-6))
    else:
        net = (BCNetwork if phases is None else PhaseBC)(settings.hidden_dims, settings.residual_pose)
    # What the network sees beside the state: the phases, or the deltas.
    extra = deltas if history else None if phases is None else torch.as_tensor(phases)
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
        clean = state = s[idx]
        given = None if extra is None else extra[idx]
        if settings.noise_eta > 0:
            state, _ = inject_state_noise(clean, sigma_hat, settings.noise_eta, settings.noise_fraction, dims)
            if history_noise:  # each past state drifts on its own: the deltas see both drifts
                past = [
                    inject_state_noise(clean, sigma_hat, settings.noise_eta, settings.noise_fraction, dims)[0]
                    for _ in history
                ]
                given = given + (state - clean)[:, None] - torch.stack(past, 1) + clean[:, None]
        out = net(state) if given is None else net(state, given)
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


def state_deltas(states: np.ndarray, episode: np.ndarray, lags: tuple[int, ...]) -> np.ndarray:
    """(N, len(lags), 11): each frame's state minus its episode's state ``lag`` frames earlier (the
    first frame's when the episode is younger), robot frame: its positions' differences are the
    object frame's too."""
    if not (np.diff(episode) >= 0).all():
        raise ValueError("the frames must be sorted by episode")
    index, start = np.arange(len(states)), np.searchsorted(episode, episode)
    return np.stack([states - states[np.maximum(index - lag, start)] for lag in lags], axis=1)


class HistoryBC(BCNetwork):
    """BC given, beside the 11-D state, how the state changed over the last ``lags`` steps (each
    difference standardised): a memory of the recent motion, e.g. whether the sticks still close."""

    def __init__(self, hidden_dims: list[int], residual_pose: bool, lags: tuple[int, ...]):
        super().__init__(hidden_dims, residual_pose)
        self.lags = tuple(lags)
        self.mlp = build_mlp(STATE_DIM * (1 + len(self.lags)), ACTION_DIM, hidden_dims)
        self.register_buffer("delta_std", torch.ones(len(self.lags), STATE_DIM))

    def forward(self, state: Tensor, deltas: Tensor) -> Tensor:
        x = torch.cat([self.normalise(state), (deltas / self.delta_std).flatten(1)], -1)
        return self.pose_from_output(state, self.mlp(x))


class HistoryLearner:
    """A trained :class:`HistoryBC` as a robot-frame policy of one episode at a time; ``reset``
    between episodes (the first state stands in for the states before it)."""

    def __init__(self, net: HistoryBC, frame: str):
        self.net, self.frame = net, frame
        self.reset()

    def reset(self) -> None:
        self.past: list[np.ndarray] = []

    def __call__(self, states: np.ndarray) -> np.ndarray:
        state = np.asarray(states, dtype=np.float64).reshape(STATE_DIM)
        self.past.append(state)
        deltas = np.stack([state - self.past[max(len(self.past) - 1 - lag, 0)] for lag in self.net.lags])
        with torch.no_grad():
            s, _ = to_frame(state[None], None, self.frame)
            out = self.net(s, torch.as_tensor(deltas[None], dtype=torch.float32))
            out = from_frame(out, state[None], self.frame)
        self.past = self.past[-max(self.net.lags) - 1 :]
        return out.numpy().astype(np.float64)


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

    def __init__(self, learners: list[Learner | HistoryLearner]):
        self.learners = learners

    def reset(self) -> None:
        for learner in self.learners:
            if isinstance(learner, HistoryLearner):
                learner.reset()

    def __call__(self, states: np.ndarray) -> np.ndarray:
        out = np.mean([learner(states) for learner in self.learners], axis=0)
        out[:, QUAT] /= np.linalg.norm(out[:, QUAT], axis=1, keepdims=True)
        return out


def as_policy(nets: list[BCNetwork], frame: str) -> Learner | HistoryLearner | MeanLearner:
    learners = [(HistoryLearner if isinstance(net, HistoryBC) else Learner)(net, frame) for net in nets]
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
