"""The minibatch loop of the trainers over tensors in memory that are not ``lerobot-train``'s.

noise_gym's BC (paper Fig. 5), the research scripts' BC (``experiments/common/bc_trainer.py``) and
the benchmarks' bare reference loop all step with :func:`fit`, their batches' rows drawn by one of
the samplers here. The agents of the tables train with ``lerobot-train``'s own loop (:mod:`.train`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator

import torch
from torch import Tensor


def uniform_rows(
    n: int, batch_size: int, steps: int, generator: torch.Generator | None = None
) -> Iterator[Tensor]:
    """``steps`` batches of row indices into ``n`` rows, drawn with replacement."""
    for _ in range(steps):
        yield torch.randint(n, (batch_size,), generator=generator)


def weighted_rows(
    weights: Tensor, batch_size: int, steps: int, generator: torch.Generator | None = None
) -> Iterator[Tensor]:
    """``steps`` batches drawn with replacement, row ``i`` with probability ``weights[i] / sum``."""
    probs = weights / weights.sum()
    for _ in range(steps):
        yield torch.multinomial(probs, batch_size, replacement=True, generator=generator)


def epoch_rows(
    n: int, batch_size: int, steps: int, generator: torch.Generator | None = None
) -> Iterator[Tensor]:
    """``steps`` batches in ``lerobot-train``'s order: a new permutation each epoch, its last short
    batch kept."""
    done = 0
    while done < steps:
        for rows in torch.randperm(n, generator=generator).split(batch_size):
            yield rows
            done += 1
            if done == steps:
                return


def fit(
    loss_of: Callable[[Tensor], Tensor],
    optimizer: torch.optim.Optimizer,
    batches: Iterable,
    grad_clip: float | None = None,
    scheduler: torch.optim.lr_scheduler.LRScheduler | None = None,
    after_step: Callable[[], None] | None = None,
) -> None:
    """One optimiser step per batch on ``loss_of(batch)``: the gradient norm clipped to ``grad_clip``
    (``lerobot-train`` clips at its optimizer's ``grad_clip_norm``), then ``scheduler`` and
    ``after_step`` (e.g. an average of the weights) stepped."""
    parameters = [p for group in optimizer.param_groups for p in group["params"]]
    for batch in batches:
        loss = loss_of(batch)
        optimizer.zero_grad()
        loss.backward()
        if grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(parameters, grad_clip)
        optimizer.step()
        if scheduler is not None:
            scheduler.step()
        if after_step is not None:
            after_step()
