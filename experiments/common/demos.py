"""Demonstrations in memory: a dataset's frames as arrays, their frames of reference, the
expert's phase of each frame, and keyframe weights."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation
from torch import Tensor

from lerobot_chopsticks.frames import action_from_object_frame, action_to_object_frame, state_to_object_frame
from lerobot_chopsticks.layout import OBJECT, OPENING, POS, QUAT


@dataclass
class Demos:
    states: np.ndarray  # (N, 11) robot frame
    actions: np.ndarray  # (N, 8) robot frame
    episode: np.ndarray  # (N,)


def load_demos(root: Path, episodes: int | None = None) -> Demos:
    """A collected dataset's frames, or an ``.npz`` written by ``noisy-demos``."""
    import pyarrow.parquet as pq

    if root.suffix == ".npz":
        z = np.load(root)
        d = Demos(z["states"], z["actions"], z["episode"])
        keep = np.ones(len(d.episode), bool) if episodes is None else d.episode < episodes
        return Demos(d.states[keep], d.actions[keep], d.episode[keep])

    table = pq.read_table(sorted((root / "data").rglob("*.parquet")), columns=None)
    states = np.stack(table.column("observation.state").to_numpy(zero_copy_only=False)).astype(np.float64)
    actions = np.stack(table.column("action").to_numpy(zero_copy_only=False)).astype(np.float64)
    episode = table.column("episode_index").to_numpy()
    if episodes is not None:
        keep = episode < episodes
        states, actions, episode = states[keep], actions[keep], episode[keep]
    return Demos(states, actions, episode)


def _sticks_rotation(states: np.ndarray) -> torch.Tensor:
    """(N, 3, 3) rotations of the states' sticks (wxyz quaternions) into the world."""
    matrices = Rotation.from_quat(np.asarray(states)[:, QUAT], scalar_first=True).as_matrix()
    return torch.as_tensor(matrices, dtype=torch.float32)


def to_frame(states: np.ndarray, actions: np.ndarray | None, frame: str):
    """States and actions in ``frame``: robot, object (positions relative to the object) or
    sticks (those relative positions rotated into the state's sticks frame, where the expert
    decides: ``x`` along the sticks, ``y`` towards the top stick)."""
    s = torch.as_tensor(states, dtype=torch.float32)
    a = None if actions is None else torch.as_tensor(actions, dtype=torch.float32)
    if frame in ("object", "sticks"):
        origin = s[:, OBJECT]
        s = state_to_object_frame(s)
        a = None if a is None else action_to_object_frame(a, origin)
    if frame == "sticks":
        to_sticks = _sticks_rotation(states).transpose(1, 2)
        s[:, POS] = (to_sticks @ s[:, POS, None])[..., 0]
        if a is not None:
            a[:, POS] = (to_sticks @ a[:, POS, None])[..., 0]
    return s, a


def from_frame(actions: Tensor, states: np.ndarray, frame: str) -> Tensor:
    """Robot-frame actions from ``frame``'s (the inverse of :func:`to_frame` on the action)."""
    out = actions.clone()
    if frame == "sticks":
        out[:, POS] = (_sticks_rotation(states) @ out[:, POS, None])[..., 0]
    if frame in ("object", "sticks"):
        out = action_from_object_frame(
            out, torch.as_tensor(np.asarray(states)[:, OBJECT], dtype=torch.float32)
        )
    return out


PHASES = ("approach", "descend", "close", "lift")


def demo_phases(root: Path, demos: Demos, task: str) -> np.ndarray:
    """The phase of each demonstration frame, replayed by the expert with the episode's own style."""
    import pyarrow.parquet as pq

    from lerobot_chopsticks.sim.expert import ScriptedExpert

    table = pq.read_table(
        sorted((root / "meta" / "episodes").rglob("*.parquet")), columns=["episode_index", "seed"]
    )
    seed_of = dict(
        zip(table.column("episode_index").to_pylist(), table.column("seed").to_pylist(), strict=True)
    )
    expert, last, phases = ScriptedExpert(task), None, []
    for state, episode in zip(demos.states, demos.episode, strict=True):
        if episode != last:
            expert.reset(seed_of[int(episode)])
            last = episode
        expert.act(state)
        phases.append(PHASES.index(expert.phase))
    return np.array(phases)


def keyframe_weights(demos: Demos, window: int, weight: float) -> np.ndarray:
    """Sampling weights that favour the frames near the expert's decisions (Wen et al., "Keyframe-
    Focused Visual Imitation Learning", ICML 2021): ``weight`` within ``window`` steps of a frame
    whose opening command jumps by more than 10 mrad (the close) or whose commanded vertical motion
    turns from down to up (the lift); 1 elsewhere."""
    opening_jump = np.abs(np.diff(demos.actions[:, OPENING], prepend=demos.actions[:1, OPENING])) > 0.01
    dz = demos.actions[:, 2] - demos.states[:, 2]
    turns_up = (dz > 0) & (np.roll(dz, 1) <= 0)
    same_episode = demos.episode == np.roll(demos.episode, 1)
    keys = np.flatnonzero((opening_jump | turns_up) & same_episode)
    near = np.zeros(len(demos.episode), bool)
    for k in keys:
        lo, hi = max(0, k - window), k + window + 1
        near[lo:hi] |= demos.episode[lo:hi] == demos.episode[k]
    return np.where(near, weight, 1.0)
