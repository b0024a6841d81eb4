"""The k-NN core of ``knn`` and ``bc_knn_ensemble``: settings, features, k-d tree, index, history.

The k-NN's input is the history of the last ``n_history`` states. The index takes it from the
indexed frames themselves (the previous frames of the same episode, the episode's first frame
before its start) rather than from LeRobot's ``observation_delta_indices``: with delta indices
LeRobotDataset needs about 8x longer per item (2.0 vs 0.24 ms measured), which the ensemble would
pay on every BC step. At inference :class:`StateHistory` keeps the same history, padded the same
way after ``reset()``.

Distance: the Euclidean distance between features into which the weights are folded (see
:func:`pose_features`), so that its square is the BC loss's form with the k-NN's weights, rotation
part included (||R1 - R2||_F^2 = 8 (1 - <q1, q2>^2)). Queries go to an exact k-d tree (scipy's
cKDTree, in the features' principal axes) over the features of every indexed frame, both derived
from the buffers when first needed.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from typing import Any

import mujoco
import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor, nn

from lerobot_chopsticks.layout import ACTION_DIM, OBJECT, OPENING, POS, QUAT, STATE_DIM
from lerobot_chopsticks.policies.common.settings import KnnSettings

logger = logging.getLogger(__name__)

FRAME_INDEX_KEY = "index"  # LeRobotDataset's global frame index, kept by the processors
EPISODE_INDEX_KEY = "episode_index"


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) in (w, x, y, z) order (normalised first).

    MuJoCo's ``mju_quat2Mat``, one quaternion at a time. A zero quaternion gives NaN (reported later).
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        q = np.asarray(q, dtype=np.float64) / np.linalg.norm(q, axis=-1, keepdims=True)
    flat = np.ascontiguousarray(q.reshape(-1, 4))
    out = np.empty((flat.shape[0], 9))
    for quat, matrix in zip(flat, out, strict=True):
        mujoco.mju_quat2Mat(matrix, quat)
    return out.reshape(*q.shape[:-1], 3, 3)


def pose_features(history: np.ndarray, settings: KnnSettings) -> np.ndarray:
    """Features (B, D) of state histories (B, n_history, 11), oldest first, weights folded in.

    Per pose: sqrt(w_pos) * tip, sqrt(w_rot / 8) * rotation matrix, sqrt(w_open) * opening; then
    sqrt(w_obj) * the current object position. NumPy, float64: the search is NumPy's (cKDTree), and
    for one query a handful of NumPy operations cost a fraction of their torch equivalents.
    """
    if history.ndim != 3 or history.shape[1:] != (settings.n_history, STATE_DIM):
        raise ValueError(
            f"k-NN input must be state histories of shape (B, {settings.n_history}, {STATE_DIM}), "
            f"got {tuple(history.shape)}"
        )
    history = np.asarray(history, dtype=np.float64)
    batch = history.shape[0]
    parts = [
        math.sqrt(settings.position_weight) * history[..., POS].reshape(batch, -1),
        math.sqrt(settings.rotation_weight / 8) * quat_to_matrix(history[..., QUAT]).reshape(batch, -1),
        math.sqrt(settings.opening_weight) * history[..., OPENING].reshape(batch, -1),
        math.sqrt(settings.object_weight) * history[:, -1, OBJECT],
    ]
    return np.concatenate(parts, axis=-1)


class PrincipalAxesTree:
    """Exact k-nearest-neighbour search with a k-d tree in the points' principal axes.

    Centring and rotating change no distance, but they align the tree's axis-parallel splits with
    the directions the demonstrations spread along: queries get about 5x faster on 900k frames.
    """

    def __init__(self, points: np.ndarray):
        self.center = points.mean(0)
        centred = points - self.center
        _, self.axes = np.linalg.eigh(centred.T @ centred)
        self.tree = cKDTree(centred @ self.axes)
        self.size = points.shape[0]

    def query(self, points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Distances and rows (B, min(k, size)) of the nearest points, nearest first."""
        k = min(k, self.size)
        dist, rows = self.tree.query((points - self.center) @ self.axes, k=k)
        return np.asarray(dist).reshape(-1, k), np.asarray(rows).reshape(-1, k)


class StateHistory:
    """The last ``n`` states at inference; after ``reset()`` the first state fills all of it.

    The same padding as the index's at an episode's start (see :meth:`KnnIndex.history_rows`).
    """

    def __init__(self, n: int):
        self._states: deque[Tensor] = deque(maxlen=n)

    def reset(self) -> None:
        self._states.clear()

    def push(self, state: Tensor) -> Tensor:
        """Add the current states (B, 11); return the histories (B, n, 11), oldest first."""
        if self._states and self._states[-1].shape != state.shape:
            raise ValueError(
                f"state batch changed from {tuple(self._states[-1].shape)} to {tuple(state.shape)} "
                "without reset()"
            )
        if not self._states:
            self._states.extend([state] * self._states.maxlen)
        else:
            self._states.append(state)
        return torch.stack(tuple(self._states), dim=1)


class KnnIndex(nn.Module):
    """The indexed demonstration frames (buffers, saved with the policy) and a k-d tree over them.

    Buffers: ``states`` (N, 11) in the policy's frame, ``actions`` (N, 8), and the dataset's
    ``frame_index`` (N,) and ``episode_index`` (N,), sorted by frame index. Frames added in
    training wait in a queue until :meth:`finalize` merges them (called by queries and before
    saving). The features and the tree are derived from the buffers when first needed.
    """

    _BUFFERS = ("states", "actions", "frame_index", "episode_index")

    def __init__(self, settings: KnnSettings):
        super().__init__()
        self.settings = settings
        self.register_buffer("states", torch.zeros(0, STATE_DIM))
        self.register_buffer("actions", torch.zeros(0, ACTION_DIM))
        self.register_buffer("frame_index", torch.zeros(0, dtype=torch.long))
        self.register_buffer("episode_index", torch.zeros(0, dtype=torch.long))
        self._queue: list[tuple[Tensor, Tensor, Tensor, Tensor]] = []
        self._seen: Tensor | None = None  # bool by frame index: indexed or queued
        self._features: np.ndarray | None = None
        self._tree: PrincipalAxesTree | None = None

    def __len__(self) -> int:
        return self.states.shape[0]

    def _load_from_state_dict(
        self, state_dict: dict[str, Tensor], prefix: str, *args: Any, **kwargs: Any
    ) -> None:
        # The index's size is the checkpoint's, not the empty one of a fresh instance.
        for name in self._BUFFERS:
            if prefix + name in state_dict:
                current = getattr(self, name)
                setattr(self, name, torch.empty_like(state_dict[prefix + name], device=current.device))
        self._queue, self._seen = [], None
        self._features = self._tree = None
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def check_loaded(self) -> None:
        """Raise ValueError unless the buffers (of a checkpoint) hold one row per frame each, and some."""
        rows = len(self)
        expected = {"states": (rows, STATE_DIM), "actions": (rows, ACTION_DIM), "frame_index": (rows,)}
        expected["episode_index"] = (rows,)
        shapes = {name: tuple(getattr(self, name).shape) for name in self._BUFFERS}
        if shapes != expected:
            found = ", ".join(f"index.{name} {' x '.join(map(str, shape))}" for name, shape in shapes.items())
            raise ValueError(
                f"the k-NN index's buffers disagree ({found}); expected one row per frame in each, "
                f"{STATE_DIM} state and {ACTION_DIM} action values"
            )
        if rows == 0:
            raise ValueError("the k-NN index is empty (the checkpoint of a k-NN that indexed no frame)")

    def add(self, state: Tensor, action: Tensor, frame_index: Tensor, episode_index: Tensor) -> None:
        """Queue the frames (states (B, 11), actions (B, 8)) that are neither indexed nor queued yet."""
        frame_index = frame_index.reshape(-1).long().cpu()
        seen = self._seen_mask(int(frame_index.max()) + 1)
        new = ~seen[frame_index]
        if not new.any():
            return
        seen[frame_index] = True
        device = self.states.device
        rows = new.to(state.device)
        self._queue.append(
            (
                state[rows].detach().float().to(device),
                action[rows].detach().float().to(device),
                frame_index[new].to(device),
                episode_index.reshape(-1)[rows].long().to(device),
            )
        )

    def _seen_mask(self, size: int) -> Tensor:
        """Bool by frame index, at least ``size`` long: indexed or queued."""
        if self._seen is None:
            indexed = self.frame_index.cpu()
            self._seen = torch.zeros(int(indexed.max()) + 1 if indexed.numel() else 0, dtype=torch.bool)
            self._seen[indexed] = True
        if size > self._seen.numel():
            self._seen = torch.cat([self._seen, torch.zeros(size - self._seen.numel(), dtype=torch.bool)])
        return self._seen

    def finalize(self) -> bool:
        """Merge the queue into the buffers (one row per frame index, sorted); True if it held any."""
        if not self._queue:
            return False
        merged = [
            torch.cat([getattr(self, name), *parts])
            for name, parts in zip(self._BUFFERS, zip(*self._queue, strict=True), strict=True)
        ]
        self._queue = []
        order = torch.argsort(merged[2], stable=True)
        sorted_frames = merged[2][order]
        first = torch.ones_like(sorted_frames, dtype=torch.bool)
        first[1:] = sorted_frames[1:] != sorted_frames[:-1]
        keep = order[first]
        for name, values in zip(self._BUFFERS, merged, strict=True):
            setattr(self, name, values[keep].contiguous())
        self._features = self._tree = None
        logger.info(
            "k-NN index: %d frames of %d episodes", len(self), torch.unique(self.episode_index).numel()
        )
        return True

    def history_rows(self) -> Tensor:
        """Rows (N, n_history) of each frame's history, oldest first.

        Frame f's history is frames f - n_history + 1 .. f of its episode, clamped to the episode's
        first indexed frame, like LeRobot's padding with delta indices. While the index is incomplete
        (mid-epoch), a missing frame is replaced by the next indexed one.
        """
        frames, episodes = self.frame_index, self.episode_index
        first_of_episode = torch.full((int(episodes.max()) + 1,), int(frames.max()), dtype=frames.dtype)
        first_of_episode = first_of_episode.scatter_reduce(0, episodes, frames, reduce="amin")[episodes]
        offsets = torch.arange(1 - self.settings.n_history, 1, dtype=frames.dtype)
        wanted = torch.maximum(frames[:, None] + offsets, first_of_episode[:, None])
        return torch.searchsorted(frames, wanted)

    def features(self) -> np.ndarray:
        """Features (N, D) of every indexed frame's history."""
        self.finalize()
        if len(self) == 0:
            raise RuntimeError(
                "the k-NN index is empty: build it with lerobot-train or load a trained checkpoint"
            )
        if self._features is None:
            self._features = pose_features(self.states[self.history_rows()].cpu().numpy(), self.settings)
            bad = ~np.isfinite(self._features).all(-1)
            if bad.any():
                self._features, row = None, int(np.flatnonzero(bad)[0])
                raise ValueError(
                    f"k-NN index: frame {int(self.frame_index[row])} (episode {int(self.episode_index[row])}) "
                    "or one of its history has a non-finite state or a zero quaternion"
                )
        return self._features

    def tree(self) -> PrincipalAxesTree:
        features = self.features()
        if self._tree is None:
            self._tree = PrincipalAxesTree(features)
        return self._tree

    def query(self, features: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Distances (B, k) and rows (B, k) of the k nearest indexed frames, nearest first."""
        return self.tree().query(features, k)

    def vote(self, dist: np.ndarray, rows: np.ndarray) -> Tensor:
        """The neighbours' actions averaged with weights 1 / distance (B, 8), on the buffers' device.

        An exact match (distance 0) gets all the weight. Quaternions are sign-aligned with the
        nearest neighbour's before averaging, then normalised.
        """
        exact = dist == 0
        weights = np.where(exact.any(-1, keepdims=True), exact, 1.0 / np.maximum(dist, 1e-12))
        weights /= weights.sum(-1, keepdims=True)
        actions = self.actions.cpu().numpy()[rows].astype(np.float64)  # (B, k, 8)
        quats = actions[..., QUAT]
        actions[..., QUAT] = np.where((quats * quats[:, :1]).sum(-1, keepdims=True) < 0, -quats, quats)
        mean = np.einsum("bk,bkd->bd", weights, actions)
        mean[:, QUAT] /= np.linalg.norm(mean[:, QUAT], axis=-1, keepdims=True)
        return torch.from_numpy(mean).to(self.actions)

    def held_out_distances(
        self, k: int, holdout_fraction: float, max_queries: int, seed: int = 0
    ) -> np.ndarray:
        """Mean distance to the k nearest neighbours of frames of held-out episodes, among the others.

        A random ``holdout_fraction`` of the episodes (at least one, never all) is held out; up to
        ``max_queries`` of their frames (a seeded random sample) query a tree of the other frames.
        """
        features = self.features()
        episode_index = self.episode_index.cpu().numpy()
        episodes = np.unique(episode_index)
        if episodes.size < 2:
            raise ValueError(f"need at least 2 indexed episodes to hold some out, got {episodes.size}")
        rng = np.random.default_rng(seed)
        n_held = min(max(1, round(holdout_fraction * episodes.size)), episodes.size - 1)
        is_held = np.isin(episode_index, rng.permutation(episodes)[:n_held])
        queries = features[is_held]
        if queries.shape[0] > max_queries:
            queries = queries[rng.permutation(queries.shape[0])[:max_queries]]
        dist, _ = PrincipalAxesTree(features[~is_held]).query(queries, k)
        return dist.mean(-1)
