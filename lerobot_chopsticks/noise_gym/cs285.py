"""The paper's MuJoCo demonstrations and experts: UC Berkeley CS285 (Fall 2020) homework 1.

The reference folder (given by the user: ``reproduce --noise_gym_reference=PATH``; a source
checkout finds ``../shared/reference/cs285_hw1/`` beside the project, see its README) holds the
homework's pickles as plain ``.npz``: ``expert_data_<Env>-v2.npz`` with keys
``path<i>_observation`` / ``path<i>_action`` / ``path<i>_reward`` per trajectory, and
``expert_policy_<Env>.npz``, a tanh MLP on normalised observations (``obsnorm_mean``,
``obsnorm_meansq``, ``hidden<j>_W`` / ``hidden<j>_b``, ``out_W`` / ``out_b``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

# Beside a source checkout only: an installed wheel has no such folder, its user gives the path.
REFERENCE_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "reference" / "cs285_hw1"


@dataclass
class ExpertData:
    states: np.ndarray  # (steps, obs_dim) float64, all trajectories in order
    actions: np.ndarray  # (steps, act_dim)
    returns: np.ndarray  # (trajectories,) sum of each trajectory's rewards


def _get(arrays, path: Path, key: str) -> np.ndarray:
    if key not in arrays:
        raise KeyError(f"{path}: no key {key!r} (keys: {sorted(arrays)})")
    return arrays[key]


def load_expert_data(path: Path) -> ExpertData:
    """All trajectories ``path0_*``, ``path1_*``, ... of an ``expert_data_*.npz`` file."""
    path = Path(path)
    with np.load(path) as f:
        arrays = dict(f)
    n = 0
    while f"path{n}_observation" in arrays:
        n += 1
    if n == 0:
        raise KeyError(f"{path}: no key 'path0_observation' (keys: {sorted(arrays)})")
    states, actions, returns = [], [], []
    for i in range(n):
        obs, act = _get(arrays, path, f"path{i}_observation"), _get(arrays, path, f"path{i}_action")
        if len(obs) != len(act):
            raise ValueError(f"{path}: path{i} has {len(obs)} observations but {len(act)} actions")
        states.append(obs)
        actions.append(act)
        returns.append(float(_get(arrays, path, f"path{i}_reward").sum()))
    return ExpertData(
        states=np.concatenate(states).astype(np.float64),
        actions=np.concatenate(actions).astype(np.float64),
        returns=np.array(returns),
    )


class ExpertPolicy:
    """The deterministic action (the Gaussian's mean) of an ``expert_policy_*.npz`` MLP.

    Normalisation as in the homework: (obs - mean) / (std + 1e-6), std = sqrt(meansq - mean^2).
    """

    def __init__(self, path: Path):
        path = Path(path)
        with np.load(path) as f:
            arrays = dict(f)
        nonlin = str(_get(arrays, path, "nonlin"))
        if nonlin != "tanh":
            raise ValueError(f"{path}: key 'nonlin' is {nonlin!r}, only 'tanh' is supported")
        self.mean = _get(arrays, path, "obsnorm_mean").reshape(-1).astype(np.float64)
        meansq = _get(arrays, path, "obsnorm_meansq").reshape(-1).astype(np.float64)
        self.std = np.sqrt(np.maximum(meansq - self.mean**2, 0.0))
        self.hidden = []
        while f"hidden{len(self.hidden)}_W" in arrays:
            j = len(self.hidden)
            self.hidden.append((arrays[f"hidden{j}_W"], _get(arrays, path, f"hidden{j}_b").reshape(-1)))
        self.out = (_get(arrays, path, "out_W"), _get(arrays, path, "out_b").reshape(-1))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        h = (np.asarray(obs, dtype=np.float64) - self.mean) / (self.std + 1e-6)
        for w, b in self.hidden:
            h = np.tanh(h @ w + b)
        return h @ self.out[0] + self.out[1]
