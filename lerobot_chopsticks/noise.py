"""Synthetic corrective labels by state-noise injection (paper Sec. II-B, Appendix B).

In every training batch a fraction of the samples get their state replaced by
``state + eps``, ``eps ~ N(0, diag(eta * sigma_hat))``; their action labels are kept, so the
demonstrated action becomes the label for a nearby, deviated state. ``eta = 0`` is plain BC.
Used by the ``noise_bc`` policy and by the MuJoCo noise-injection experiments alike.
"""

from __future__ import annotations

import torch


def inject_state_noise(
    states: torch.Tensor,
    sigma_hat: torch.Tensor,
    eta: float,
    fraction: float,
    dims: torch.Tensor | None = None,
    generator: torch.Generator | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Return ``(noisy_states, mask)`` for a batch of states of shape (B, D).

    ``mask`` (B,) marks the ``round(fraction * B)`` samples, drawn without replacement, whose
    state got noise. ``sigma_hat`` (D,) is the per-dimension spread of the training states and
    ``eta * sigma_hat`` the noise's standard deviation; ``dims`` (D,), bool or float, multiplies
    it per dimension (False / 0: no noise there; default: all 1). The input is not modified.
    """
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"noise fraction must be in [0, 1], got {fraction}")
    if eta < 0:
        raise ValueError(f"noise scale eta must be >= 0, got {eta}")
    batch = states.shape[0]
    mask = torch.zeros(batch, dtype=torch.bool, device=states.device)
    n_noisy = round(fraction * batch)
    if eta == 0 or n_noisy == 0:
        return states, mask
    rows = torch.randperm(batch, generator=generator, device="cpu")[:n_noisy].to(states.device)
    mask[rows] = True
    std = eta * sigma_hat.to(states)
    if dims is not None:
        std = std * dims.to(states)
    eps = torch.randn(n_noisy, states.shape[1], generator=generator, device="cpu").to(states) * std
    noisy = states.clone()
    noisy[rows] = noisy[rows] + eps
    return noisy, mask
