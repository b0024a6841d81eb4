"""Batched episodes: one policy call per time step for all still-running episodes."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass
class Rollouts:
    returns: np.ndarray  # (episodes,) undiscounted sum of rewards
    lengths: np.ndarray  # (episodes,) steps until termination or truncation
    states: np.ndarray  # (steps, obs_dim) every observation a policy acted on, if recorded
    actions: np.ndarray  # (steps, act_dim) the actions taken on them, if recorded


def rollout(
    env_id: str,
    policy: Policy,
    seeds: Sequence[int],
    record: bool = False,
    env_kwargs: Mapping | None = None,
) -> Rollouts:
    """Run one episode per seed (``env.reset(seed=s)``) of ``gym.make(env_id, **env_kwargs)``
    with ``policy`` mapping (N, obs) -> (N, act).

    Actions are clipped to the action space. Episodes end at termination or at the registered
    time limit. With ``record`` the (observation, action) pairs are returned, in episode order.
    """
    envs = [gym.make(env_id, **(env_kwargs or {})) for _ in seeds]
    space = envs[0].action_space
    obs = np.stack([env.reset(seed=int(s))[0] for env, s in zip(envs, seeds, strict=True)])
    returns = np.zeros(len(envs))
    lengths = np.zeros(len(envs), dtype=int)
    running = np.ones(len(envs), dtype=bool)
    states: list[list[np.ndarray]] = [[] for _ in envs]
    actions: list[list[np.ndarray]] = [[] for _ in envs]
    while running.any():
        idx = np.flatnonzero(running)
        act = np.clip(np.asarray(policy(obs[idx]), dtype=np.float64), space.low, space.high)
        for a, i in zip(act, idx, strict=True):
            if record:
                states[i].append(obs[i].copy())
                actions[i].append(a)
            obs[i], reward, terminated, truncated, _ = envs[i].step(a)
            returns[i] += reward
            lengths[i] += 1
            running[i] = not (terminated or truncated)
    for env in envs:
        env.close()
    obs_dim, act_dim = obs.shape[1], space.shape[0]
    return Rollouts(
        returns=returns,
        lengths=lengths,
        states=np.array([s for ep in states for s in ep]).reshape(-1, obs_dim),
        actions=np.array([a for ep in actions for a in ep]).reshape(-1, act_dim),
    )
