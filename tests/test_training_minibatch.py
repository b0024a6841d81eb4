"""The minibatch loop of the in-memory trainers (noise_gym, the research scripts, the benchmarks)."""

import torch

from lerobot_chopsticks.training.minibatch import epoch_rows, fit, uniform_rows, weighted_rows


def test_epoch_rows_cover_every_row_once_per_epoch_and_keep_the_short_batch():
    batches = list(epoch_rows(10, 4, steps=5, generator=torch.Generator().manual_seed(0)))
    assert [len(b) for b in batches] == [4, 4, 2, 4, 4]
    assert sorted(torch.cat(batches[:3]).tolist()) == list(range(10))
    assert torch.cat(batches[:3]).tolist() != list(range(10))  # shuffled


def test_the_samplers_give_steps_batches_of_valid_rows():
    generator = torch.Generator().manual_seed(0)
    uniform = list(uniform_rows(7, 3, steps=4, generator=generator))
    assert len(uniform) == 4 and all(b.shape == (3,) and b.min() >= 0 and b.max() < 7 for b in uniform)
    weights = torch.tensor([0.0, 1.0, 0.0, 3.0], dtype=torch.float64)
    drawn = torch.cat(list(weighted_rows(weights, 50, steps=4, generator=generator)))
    assert set(drawn.tolist()) == {1, 3}  # rows of weight 0 never drawn
    assert (drawn == 3).sum() > (drawn == 1).sum()


def test_fit_steps_once_per_batch_with_the_gradient_clipped_and_the_hooks_called():
    weight = torch.nn.Parameter(torch.zeros(2))
    optimizer = torch.optim.SGD([weight], lr=1.0)
    scheduler = torch.optim.lr_scheduler.StepLR(optimizer, step_size=1, gamma=0.5)
    calls = []
    fit(
        lambda target: ((weight - target) ** 2).sum(),
        optimizer,
        [torch.tensor([30.0, 40.0])] * 2,
        grad_clip=5.0,
        scheduler=scheduler,
        after_step=lambda: calls.append(weight.detach().clone()),
    )
    # the gradient (-60, -80) clipped to norm 5: a step of (3, 4) at lr 1, then (3, 4) * 0.5 at lr 0.5
    torch.testing.assert_close(calls[0], torch.tensor([3.0, 4.0]))
    torch.testing.assert_close(calls[1], torch.tensor([4.5, 6.0]))
