"""A scalar measure of covariate shift, and the PCA used to picture it (paper Fig. 4).

States are compared as the 8-D chopsticks pose relative to the object (the object-centric tip
position, the orientation and the opening), each dimension divided by its spread over the
demonstrations. The shift of a set of rollout states is the mean distance from each of them to
its nearest demonstration state: 0 when an agent only visits demonstrated states.
"""

from __future__ import annotations

import numpy as np
import torch

from lerobot_chopsticks.frames import state_to_object_frame
from lerobot_chopsticks.layout import POSE


def relative_pose(states: np.ndarray) -> np.ndarray:
    """(N, 11) states -> (N, 8) object-centric poses."""
    return state_to_object_frame(torch.as_tensor(states, dtype=torch.float64)).numpy()[:, POSE]


def nearest_distances(queries: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Euclidean distance from each query row to its nearest reference row (exact, k-d tree:
    brute force over a paper-scale run's ~10^5 x 10^5 state pairs per object takes many minutes)."""
    from scipy.spatial import cKDTree

    if len(queries) == 0:
        return np.empty(0)
    distances, _ = cKDTree(np.asarray(reference, dtype=np.float64)).query(
        np.asarray(queries, dtype=np.float64)
    )
    return distances


def covariate_shift(rollout_states: np.ndarray, demo_states: np.ndarray) -> float:
    """Mean nearest-demonstration distance of the rollout states, in demo-spread units."""
    demo = relative_pose(demo_states)
    scale = demo.std(axis=0)
    scale[scale == 0] = 1.0
    return float(nearest_distances(relative_pose(rollout_states) / scale, demo / scale).mean())


def pca_basis(points: np.ndarray, n_components: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Mean and the top principal directions (rows) of ``points``."""
    mean = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - mean, full_matrices=False)
    return mean, vt[:n_components]
