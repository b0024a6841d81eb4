"""The fully connected network shared by the BC policy and the MuJoCo noise experiments."""

from __future__ import annotations

from collections.abc import Sequence

from torch import nn


def build_mlp(in_dim: int, out_dim: int, hidden: Sequence[int] = (64, 32)) -> nn.Sequential:
    """Linear layers of the given hidden widths with ReLU between them (paper: 64 x 32)."""
    layers: list[nn.Module] = []
    width = in_dim
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)
