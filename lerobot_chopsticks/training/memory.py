"""A ``LeRobotDataset``'s frames held in memory as tensors, read a batch at a time.

``lerobot-train`` reads every frame through ``LeRobotDataset.__getitem__``: a row formatted by
Hugging Face ``datasets``, a ``torch.tensor`` per value and a pandas look-up of the task, then
``default_collate`` stacks the frames back into a batch. For the state-only chopsticks datasets
that is ~90 % of a training step (``docs/PERFORMANCE.md``). :class:`InMemoryFrames` reads the
table once and answers a whole batch with one index per column (``__getitems__``, which PyTorch's
``DataLoader`` calls instead of ``__getitem__`` per frame): the same keys, dtypes and values as
LeRobot's items collated, delta-timestamp windows and their ``*_is_pad`` masks included
(``DatasetReader._get_query_indices``'s rule: clamp to the episode, pad what falls outside).

Datasets with images, videos or language columns are refused: their items need LeRobot's decoders
and transforms, which only ``lerobot-train`` applies.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from lerobot.datasets import EpisodeAwareSampler

if TYPE_CHECKING:
    from lerobot.datasets import LeRobotDataset


class NotSupportedError(ValueError):
    """What only lerobot-train does: datasets whose items need decoders (images, videos, language),
    and the training settings :func:`~lerobot_chopsticks.training.train.unsupported` lists."""


def _as_lerobot_tensor(column: np.ndarray) -> torch.Tensor:
    """A column as ``hf_transform_to_torch`` types its values: floats in torch's default dtype,
    integers as int64, booleans as bool."""
    if column.dtype == np.bool_:
        return torch.from_numpy(column.copy())
    if np.issubdtype(column.dtype, np.integer):
        return torch.from_numpy(column.astype(np.int64))
    if np.issubdtype(column.dtype, np.floating):
        return torch.from_numpy(column).to(torch.get_default_dtype())
    raise NotSupportedError(f"column of dtype {column.dtype} is not a number")


class InMemoryFrames(torch.utils.data.Dataset):
    """The frames of ``dataset`` (a ``LeRobotDataset``, its delta timestamps and episode selection
    as LeRobot's factory made it) as tensors; ``self[i]`` equals ``dataset[i]``."""

    def __init__(self, dataset: LeRobotDataset):
        meta = dataset.meta
        visual = [*meta.camera_keys, *meta.video_keys]
        if visual or meta.has_language_columns:
            what = f"visual features {sorted(set(visual))}" if visual else "language columns"
            raise NotSupportedError(
                f"{meta.root}: the in-memory trainer reads tables of numbers; this dataset has {what} "
                "(train it with lerobot-train)"
            )
        table = dataset.hf_dataset.with_format("numpy")[:]
        self.columns = {key: _as_lerobot_tensor(np.asarray(value)) for key, value in table.items()}
        self.tasks = list(meta.tasks.index)  # task_index -> task string, as meta.tasks.iloc[i].name
        absolute = self.columns["index"].numpy()
        # Absolute frame index -> row of the table (the rows are a subset when episodes are selected).
        self.row_of = np.full(int(absolute.max()) + 1 if len(absolute) else 0, -1, dtype=np.int64)
        self.row_of[absolute] = np.arange(len(absolute))
        episodes = self.columns["episode_index"].numpy()
        self.episode_start = torch.from_numpy(np.asarray(meta.episodes["dataset_from_index"])[episodes])
        self.episode_end = torch.from_numpy(np.asarray(meta.episodes["dataset_to_index"])[episodes])
        from lerobot.datasets.feature_utils import get_delta_indices

        deltas = get_delta_indices(dataset.delta_timestamps, meta.fps) if dataset.delta_timestamps else {}
        self.delta_indices = {key: torch.tensor(d, dtype=torch.int64) for key, d in deltas.items()}

    def __len__(self) -> int:
        return len(self.columns["index"])

    def __getitems__(self, indices: list[int]) -> dict[str, Any]:
        """The collated batch of the frames ``indices`` (rows of the table, as the sampler gives them)."""
        rows = torch.as_tensor(indices, dtype=torch.int64)
        batch: dict[str, Any] = {key: column[rows] for key, column in self.columns.items()}
        absolute = batch["index"][:, None]
        start, end = self.episode_start[rows][:, None], self.episode_end[rows][:, None]
        for key, deltas in self.delta_indices.items():
            query = absolute + deltas[None, :]
            batch[f"{key}_is_pad"] = (query < start) | (query >= end)
            clamped = torch.minimum(torch.maximum(query, start), end - 1)
            batch[key] = self.columns[key][torch.from_numpy(self.row_of[clamped.numpy()])]
        batch["task"] = [self.tasks[i] for i in batch["task_index"].tolist()]
        return batch

    def __getitem__(self, index: int) -> dict[str, Any]:
        batch = self.__getitems__([index])
        return {key: value[0] for key, value in batch.items()}


class VectorisedEpisodeSampler(EpisodeAwareSampler):
    """LeRobot's ``EpisodeAwareSampler`` (the same permutation of each epoch, from its own
    per-epoch generator), each epoch's frame indices computed in one vectorised pass instead of a
    ``searchsorted`` per frame (1.9 ms of a 256-frame batch). Overrides its private
    ``_iter_epoch``: ``tests/test_training.py`` checks that both yield the same indices, so a
    LeRobot upgrade that changes the sampler fails there, not silently."""

    def _iter_epoch(self, epoch: int, start: int) -> Iterator[int]:
        positions = np.arange(self._num_frames)
        if self.shuffle:
            positions = torch.randperm(self._num_frames, generator=self._epoch_generator(epoch)).numpy()
        positions = positions[start:]
        episode = np.searchsorted(self._cum_lengths, positions, side="right")
        before = np.concatenate([[0], self._cum_lengths[:-1]])[episode]
        frames = (self._starts[episode] + positions - before).tolist()
        if self._absolute_to_relative is not None:
            frames = [self._absolute_to_relative[frame] for frame in frames]
        yield from frames


def collate_batch(batch: dict[str, Any]) -> dict[str, Any]:
    """The ``DataLoader``'s ``collate_fn`` over :meth:`InMemoryFrames.__getitems__`: already a batch."""
    return batch
