"""Plausible synthetic trajectories (no simulation) for tests and the conversion benchmark."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from lerobot_chopsticks.data.trajectory import EpisodeInfo, Trajectory
from lerobot_chopsticks.layout import FPS, HOME_POSE, OBJECT, OPENING, POS, QUAT, STATE_DIM, canonicalize_quat


def synthetic_trajectory(
    seed: int, length: int = 600, object_name: str = "ball14", fps: int = FPS
) -> Trajectory:
    """A smooth random tip path with a unit quaternion, an opening in [0, 0.4] rad and an object
    that is lifted in the second half; the action is the next state's pose."""
    rng = np.random.default_rng(seed)
    steps = length + 1
    states = np.empty((steps, STATE_DIM))
    start = HOME_POSE + rng.uniform(-0.03, 0.03, 3)  # around the home tip position
    states[:, POS] = start + np.cumsum(rng.normal(0.0, 2e-4, (steps, 3)), axis=0)
    rotation_vectors = np.cumsum(rng.normal(0.0, 2e-3, (steps, 3)), axis=0) + np.array([0.0, 0.7, 0.0])
    states[:, QUAT] = canonicalize_quat(Rotation.from_rotvec(rotation_vectors).as_quat(scalar_first=True))
    states[:, OPENING] = 0.2 + 0.15 * np.sin(np.linspace(0.0, np.pi, steps) + rng.uniform(0, 1))
    states[:, OBJECT] = [*rng.uniform([0.35, -0.08], [0.5, 0.08]), 0.007]
    states[steps // 2 :, OBJECT.start + 2] += np.linspace(0.0, 0.04, steps - steps // 2)
    info = EpisodeInfo(trajectory_id=f"synthetic_{seed}", object=object_name, seed=seed, source="synthetic")
    start_time = rng.uniform(0.0, 100.0)
    return Trajectory(info, states[:-1], states[1:, :8].copy(), start_time + np.arange(length) / fps)
