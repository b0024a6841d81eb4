"""A scalar measure of covariate shift, and the PCA used to picture it (paper Fig. 4).

States are compared as the 8-D chopsticks pose relative to the object (the object-centric tip
position, the orientation and the opening), each dimension divided by its spread over the
demonstrations. The shift of a set of rollout states is the mean distance from each of them to
its nearest demonstration state: 0 when an agent only visits demonstrated states. It is
estimated from a random sample of :data:`SAMPLE` rollout states (fixed seed): the k-d tree's query
costs ~0.1 ms a state in 8-D, and a paper-scale row has up to 1.5 x 10^5 of them (100 trials of
1 500 steps), most of the report stage's 7.6 min in the 5-seed run; the sample's standard
error is well below the differences Fig. 4 shows.
"""

from __future__ import annotations

import numpy as np
import torch

from lerobot_chopsticks.frames import state_to_object_frame
from lerobot_chopsticks.layout import POSE

SAMPLE = 10_000  # rollout states per shift estimate


def relative_pose(states: np.ndarray) -> np.ndarray:
    """(N, 11) states -> (N, 8) object-centric poses."""
    return state_to_object_frame(torch.as_tensor(states, dtype=torch.float64)).numpy()[:, POSE]


class ShiftReference:
    """The demonstrations of one object as the reference of :func:`covariate_shift`: their spread
    and k-d tree built once, then queried for every row (a paper-scale run has ~10^5 demonstration
    states per object: the tree takes longer to build than one row's query)."""

    def __init__(self, demo_states: np.ndarray):
        from scipy.spatial import cKDTree

        demo = relative_pose(demo_states)
        self.scale = demo.std(axis=0)
        self.scale[self.scale == 0] = 1.0
        self.tree = cKDTree(demo / self.scale)

    def shift(self, rollout_states: np.ndarray, sample: int | None = SAMPLE) -> float:
        """Mean nearest-demonstration distance of the rollout states (of ``sample`` of them where
        there are more; None: of every one), in demo-spread units."""
        if len(rollout_states) == 0:
            return float("nan")
        if sample is not None and len(rollout_states) > sample:
            rng = np.random.default_rng(0)
            rollout_states = rollout_states[rng.choice(len(rollout_states), sample, replace=False)]
        distances, _ = self.tree.query(relative_pose(rollout_states) / self.scale, workers=-1)
        return float(distances.mean())


def covariate_shift(rollout_states: np.ndarray, demo_states: np.ndarray) -> float:
    """Mean nearest-demonstration distance of the rollout states, in demo-spread units."""
    return ShiftReference(demo_states).shift(rollout_states)


def pca_basis(points: np.ndarray, n_components: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Mean and the top principal directions (rows) of ``points``."""
    mean = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - mean, full_matrices=False)
    return mean, vt[:n_components]
