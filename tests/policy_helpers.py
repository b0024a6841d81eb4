"""Synthetic pick-like demonstrations for the policy tests and benchmarks (no simulator needed).

Each episode: the tip moves from near the home pose to the object (a minimum-jerk profile with a
small random walk), turns towards it, opens, closes on it and lifts it; the action is the next
frame's pose. Geometry loosely follows lerobot_chopsticks.sim.env (plate, home pose, opening range).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from lerobot.datasets import LeRobotDataset
from scipy.spatial.transform import Rotation

from lerobot_chopsticks.data.features import environment_state_feature
from lerobot_chopsticks.layout import ACTION_NAMES, OBJECT, POSE, STATE_NAMES, canonicalize_quat

FPS = 100


def synthetic_episode(rng: np.random.Generator, length: int = 600) -> tuple[np.ndarray, np.ndarray]:
    """States (length, 11) and actions (length, 8) of one pick."""
    obj = np.array([rng.uniform(0.3, 0.6), rng.uniform(-0.2, 0.2), 0.01])
    home = np.array([0.42, 0.0, 0.12]) + rng.normal(0.0, 0.01, 3)
    t = np.linspace(0.0, 1.0, length + 1)
    s = np.clip(t / 0.6, 0.0, 1.0)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    lift = 0.06 * np.clip((t - 0.8) / 0.2, 0.0, 1.0)
    pos = home * (1 - s[:, None]) + (obj + np.array([0.0, 0.0, 0.002])) * s[:, None]
    pos[:, 2] += lift
    pos += np.cumsum(rng.normal(0.0, 2e-4, pos.shape), axis=0) * (1 - 0.9 * s[:, None])
    yaw = np.arctan2(obj[1], obj[0]) * s + rng.normal(0.0, 0.05)
    pitch = 0.7 + 0.2 * s + rng.normal(0.0, 0.03)
    roll = np.full_like(t, 0.3 + rng.normal(0.0, 0.03))
    xyzw = Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], 1)).as_quat()
    quat = canonicalize_quat(xyzw[:, [3, 0, 1, 2]])
    opening = np.clip(
        0.12 + 0.2 * np.clip((t - 0.3) / 0.3, 0, 1) - 0.28 * np.clip((t - 0.65) / 0.1, 0, 1), 0.02, 0.4
    )
    objects = np.repeat(obj[None], len(t), axis=0)
    objects[:, 2] += lift
    states = np.concatenate([pos, quat, opening[:, None], objects], axis=1)
    return states[:-1], states[1:, POSE]


def synthetic_episodes(
    n_episodes: int, length: int = 600, seed: int = 0
) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [synthetic_episode(rng, length) for _ in range(n_episodes)]


def features(environment_state: bool = False) -> dict:
    found = {
        "observation.state": {"dtype": "float32", "shape": (len(STATE_NAMES),), "names": list(STATE_NAMES)},
        "action": {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": list(ACTION_NAMES)},
    }
    if environment_state:
        found["observation.environment_state"] = environment_state_feature()
    return found


def make_dataset(
    root: Path, n_episodes: int = 4, length: int = 60, seed: int = 0, environment_state: bool = False
) -> LeRobotDataset:
    """A finalised local LeRobotDataset ``test/chopsticks_synthetic`` at ``root``; with
    ``environment_state``, also ``observation.environment_state`` (the object position, as the
    collected datasets carry it for LeRobot's ACT and Diffusion Policy)."""
    dataset = LeRobotDataset.create(
        "test/chopsticks_synthetic", FPS, features(environment_state), root=root, use_videos=False
    )
    for states, actions in synthetic_episodes(n_episodes, length, seed):
        for state, action in zip(states, actions, strict=True):
            frame = {
                "observation.state": state.astype(np.float32),
                "action": action.astype(np.float32),
                "task": "pick",
            }
            if environment_state:
                frame["observation.environment_state"] = state[OBJECT].astype(np.float32)
            dataset.add_frame(frame)
        dataset.save_episode()
    dataset.finalize()
    return LeRobotDataset("test/chopsticks_synthetic", root=root)


def train_one_epoch(
    policy, preprocessor, dataset: LeRobotDataset, batch_size: int = 64, optimizer=None
) -> None:
    """Training-mode forward passes over one shuffled epoch, like lerobot-train's loop (optimizer optional)."""
    policy.train()
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=batch_size, shuffle=True, generator=torch.Generator().manual_seed(0)
    )
    for batch in loader:
        loss, _ = policy.forward(preprocessor(batch))
        if optimizer is not None:
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    policy.eval()
