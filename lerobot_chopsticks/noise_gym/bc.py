"""Behaviour cloning of the gymnasium experts, with or without the paper's state-noise injection."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import torch
from torch import nn

from lerobot_chopsticks.noise import inject_state_noise
from lerobot_chopsticks.policies.common.mlp import build_mlp
from lerobot_chopsticks.training.minibatch import fit, uniform_rows


@contextmanager
def single_torch_thread() -> Iterator[None]:
    """Run torch on one thread: for a 64 x 32 MLP, intra-op threads cost far more than they
    save, and on a loaded 2-core machine they made training about 10x slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


class BCAgent:
    """The trained MLP with the demo states' standardisation; maps (N, obs) -> (N, act) numpy."""

    def __init__(self, net: nn.Module, mean: torch.Tensor, std: torch.Tensor):
        self.net, self.mean, self.std = net.eval(), mean, std

    @torch.no_grad()
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(obs, dtype=torch.float32)
        return self.net((x - self.mean) / self.std).numpy().astype(np.float64)


# Per-dimension sigma_hat of the noise; its std is eta * sigma_hat. The paper's text: "sigma_hat
# is the variance of each dimension" ("var"); "sigma = eta also achieves comparable performance"
# ("unit"); "std" reads sigma_hat as the spread in the state's own units. A covariance of
# eta * variance (the other reading of N(0, sigma)) is "std" with eta -> sqrt(eta).
NOISE_SCALES = ("std", "var", "unit")


def noise_sigma_hat(states: torch.Tensor, noise_scale: str) -> torch.Tensor:
    """sigma_hat (D,) of ``states`` (N, D) under one of ``NOISE_SCALES``."""
    if noise_scale == "std":
        return states.std(dim=0)
    if noise_scale == "var":
        return states.var(dim=0)
    if noise_scale == "unit":
        return torch.ones(states.shape[1])
    raise ValueError(f"noise_scale must be one of {NOISE_SCALES}, got {noise_scale!r}")


@single_torch_thread()
def train_bc(
    states: np.ndarray,
    actions: np.ndarray,
    seed: int,
    eta: float,
    steps: int,
    fraction: float = 0.2,
    noise_scale: str = "std",
    batch_size: int = 256,
    lr: float = 1e-3,
) -> BCAgent:
    """Fit ``build_mlp`` to (state, action) pairs by MSE with Adam.

    With ``eta > 0`` a ``fraction`` of every batch has its states perturbed by
    ``inject_state_noise`` (std = eta * ``noise_sigma_hat``), labels kept.
    ``seed`` fixes the initial weights and the sequence of batches; the noise has its own
    generator, so agents with the same seed and different ``eta`` see identical batches from
    identical weights and differ only by the noise (what pairs them in the t-test).
    """
    x = torch.as_tensor(states, dtype=torch.float32)
    y = torch.as_tensor(actions, dtype=torch.float32)
    spread, sigma_hat = x.std(dim=0), noise_sigma_hat(x, noise_scale)
    mean, scale = x.mean(dim=0), torch.where(spread > 1e-6, spread, torch.ones_like(spread))
    with torch.random.fork_rng():  # seeded initial weights without touching the caller's RNG
        torch.manual_seed(seed)
        net = build_mlp(x.shape[1], y.shape[1])
    noise = torch.Generator().manual_seed(seed + 1_000_003)

    def loss_of(idx: torch.Tensor) -> torch.Tensor:
        xb, _ = inject_state_noise(x[idx], sigma_hat, eta, fraction, generator=noise)
        return nn.functional.mse_loss(net((xb - mean) / scale), y[idx])

    rows = uniform_rows(len(x), batch_size, steps, torch.Generator().manual_seed(seed))
    fit(loss_of, torch.optim.Adam(net.parameters(), lr=lr), rows)
    return BCAgent(net, mean, scale)
