"""The dataset's states and their LeRobot-style statistics in the policy's frame.

The learned policies normalise inside the model with the statistics of the frame-transformed
training states (the raw dataset's ``stats.json`` describes robot-frame data only).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch
from lerobot.utils.constants import OBS_STATE

from lerobot_chopsticks.frames import check_frame, state_to_object_frame
from lerobot_chopsticks.layout import STATE_DIM, STATE_NAMES

if TYPE_CHECKING:
    from lerobot.datasets import LeRobotDatasetMetadata


def read_states(meta: LeRobotDatasetMetadata) -> np.ndarray:
    """All ``observation.state`` rows (N, 11) of a local dataset, in frame-index order; all finite."""
    from lerobot.datasets.io_utils import load_nested_dataset

    # One batched read ([:]): a column read as table[OBS_STATE] formats every row on its own.
    table = load_nested_dataset(meta.root / "data").with_format("numpy")[:]
    states = np.asarray(table[OBS_STATE], dtype=np.float64)
    if states.ndim != 2 or states.shape[1] != STATE_DIM:
        raise ValueError(
            f"{meta.root}: {OBS_STATE} must have {STATE_DIM} values per frame, got shape {states.shape}"
        )
    bad = ~np.isfinite(states)
    if bad.any():
        row, dim = np.argwhere(bad)[0]
        frame, episode = int(table["index"][row]), int(table["episode_index"][row])
        raise ValueError(
            f"{meta.root / meta.get_data_file_path(episode)}: frame {frame} (episode {episode}): "
            f"{OBS_STATE}[{STATE_NAMES[dim]}] is {states[row, dim]}"
        )
    return states


def frame_state_stats(meta: LeRobotDatasetMetadata, frame: str) -> dict[str, np.ndarray]:
    """LeRobot-style statistics (mean, std, min, max, quantiles) of the dataset's states in ``frame``.

    Computed over every frame of the dataset, like the dataset's own ``stats.json``.
    """
    from lerobot.datasets.compute_stats import get_feature_stats

    check_frame(frame)
    states = torch.from_numpy(read_states(meta))
    if frame == "object":
        states = state_to_object_frame(states)
    return get_feature_stats(states.numpy(), axis=0, keepdims=False)
