"""Evaluation on the paper's protocol: 25 trials, the object at the centre of each 5 x 5 grid cell.

Policies run through LeRobot's own evaluation loop (``lerobot.scripts.lerobot_eval.eval_policy``)
on vectorised ``chopsticks`` envs (cell = seed mod 25); the Replay row re-runs a
demonstration's recorded actions open loop with the object where that demonstration had it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_chopsticks.env_settings import DEFAULTS
from lerobot_chopsticks.layout import STATE_DIM

# Replays start from a fresh seed (another home jitter and actuation-noise stream) so that they
# test the repeatability of the robot, not the determinism of the simulator.
from lerobot_chopsticks.seeds import EVAL_START_SEED, REPLAY_SEED_OFFSET

GRID_TRIALS = 25


@dataclass
class EvalResult:
    """Per-trial outcome of one agent on one object; ``states`` are all states it visited."""

    successes: list[bool]
    seeds: list[int]
    object_xy: list[list[float]]
    states: np.ndarray = field(repr=False)
    extra: dict = field(default_factory=dict)

    @property
    def success_rate(self) -> float:
        return 100.0 * float(np.mean(self.successes)) if self.successes else float("nan")

    def to_json(self) -> dict:
        return {
            "success_rate": self.success_rate,
            "successes": self.successes,
            "seeds": self.seeds,
            "object_xy": self.object_xy,
            **self.extra,
        }


def load_policy(env_cfg, policy_path: Path | None) -> tuple:
    """``(config, policy, preprocessor, postprocessor)`` on the CPU, in eval mode, of a trained
    policy (``policy_path``: a ``pretrained_model`` folder) or, for ``None``, the scripted expert."""
    from lerobot.configs import PreTrainedConfig
    from lerobot.policies import make_policy, make_pre_post_processors

    from lerobot_chopsticks.policies.chopsticks_expert.configuration_chopsticks_expert import (
        ChopsticksExpertConfig,
    )

    if policy_path is None:
        policy_cfg = ChopsticksExpertConfig(task=env_cfg.task, device="cpu")
    else:
        policy_cfg = PreTrainedConfig.from_pretrained(policy_path)
        policy_cfg.pretrained_path = str(policy_path)
        policy_cfg.device = "cpu"
    policy = make_policy(policy_cfg, env_cfg=env_cfg)
    policy.eval()
    preprocessor, postprocessor = make_pre_post_processors(
        policy_cfg=policy_cfg,
        pretrained_path=policy_cfg.pretrained_path,
        preprocessor_overrides={"device_processor": {"device": "cpu"}},
    )
    return policy_cfg, policy, preprocessor, postprocessor


class KnnTrace:
    """On which steps of each episode the ensemble followed the k-NN: evaluation-side instrumentation.

    It wraps this policy instance's ``select_action`` (recording its ``last_used_knn``) and ``reset``
    (which LeRobot's rollout calls before every batch of episodes, closing the running batch's
    trace). ``traces``: one (steps,) bool array per environment of every closed batch, in order.
    """

    def __init__(self, policy):
        self.traces: list[np.ndarray] = []
        self._steps: list[np.ndarray] = []
        select_action, reset = policy.select_action, policy.reset

        def traced_select_action(batch, **kwargs):
            action = select_action(batch, **kwargs)
            self._steps.append(np.asarray(policy.last_used_knn, dtype=bool))
            return action

        def traced_reset() -> None:
            self.close_batch()
            reset()

        policy.select_action, policy.reset = traced_select_action, traced_reset

    def close_batch(self) -> None:
        """End the running batch's traces (also before reading the last batch's)."""
        if self._steps:
            self.traces.extend(np.stack(self._steps, axis=1))
        self._steps = []

    def episode_reports(self) -> list[dict[str, float]]:
        """Per closed trace: its steps, k-NN steps and their fraction, and the switches BC -> k-NN.

        With batched environments each trace runs until its whole batch is done
        (:func:`knn_shares` cuts it at the episode's own end)."""
        return [
            {
                "steps": len(used),
                "knn_steps": int(used.sum()),
                "knn_fraction": int(used.sum()) / len(used),
                "switches_to_knn": int((used[1:] & ~used[:-1]).sum() + used[0]),
            }
            for used in self.traces
        ]


def knn_shares(traces: list[np.ndarray], episode_index: np.ndarray, episodes: int) -> list[float]:
    """Each episode's share of steps on which the ensemble followed the k-NN: its trace (one per
    environment of each batch, in episode order; a batch steps every environment until its last is
    done) cut at the episode's own end, its frames in LeRobot's episode data less the last
    observation's frame."""
    steps = np.bincount(episode_index, minlength=episodes)[:episodes] - 1
    if len(traces) < episodes:
        raise ValueError(f"the ensemble traced {len(traces)} episodes of {episodes}")
    # The last batch's spare environments (beyond ``episodes``) ran too: their traces are dropped.
    return [float(trace[:n].mean()) for trace, n in zip(traces[:episodes], steps, strict=True)]


def run_eval_policy(
    env_cfg, policy_path: Path | None, episodes: int, start_seed: int, batch_size: int
) -> dict:
    """LeRobot's ``eval_policy`` (with the episode data) of ``load_policy(env_cfg, policy_path)``
    on ``episodes`` envs of ``env_cfg`` seeded ``start_seed, start_seed + 1, ...``; for the
    ensemble, with each episode's share of steps on which it followed the k-NN (``knn_share``)."""
    import torch
    from lerobot.envs import make_env, make_env_pre_post_processors
    from lerobot.scripts.lerobot_eval import eval_policy

    torch.set_num_threads(1)  # one process per core; tiny networks gain nothing from threads
    envs = make_env(env_cfg, n_envs=min(batch_size, episodes), use_async_envs=False)
    vec_env = next(iter(next(iter(envs.values())).values()))
    try:
        policy_cfg, policy, preprocessor, postprocessor = load_policy(env_cfg, policy_path)
        trace = KnnTrace(policy) if hasattr(policy, "last_used_knn") else None  # the ensemble
        env_pre, env_post = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=policy_cfg)
        with torch.no_grad():
            info = eval_policy(
                vec_env,
                policy,
                env_pre,
                env_post,
                preprocessor,
                postprocessor,
                n_episodes=episodes,
                start_seed=start_seed,
                return_episode_data=True,
            )
        if trace is not None:
            trace.close_batch()
            info["knn_share"] = knn_shares(trace.traces, info["episodes"]["episode_index"].numpy(), episodes)
        return info
    finally:
        vec_env.close()


def evaluate_policy(
    task: str,
    policy_path: Path | None,
    trials: int = GRID_TRIALS,
    episode_length: int = DEFAULTS.episode_length,
    batch_size: int = GRID_TRIALS,
    model_error: float = DEFAULTS.model_error,
) -> EvalResult:
    """Run a trained policy (``policy_path``: a ``pretrained_model`` folder) or, for ``None``,
    the scripted expert (mean style) for ``trials`` grid placements of ``task``."""
    from lerobot.utils.constants import OBS_STATE

    from lerobot_chopsticks.envs import ChopsticksEnvConfig
    from lerobot_chopsticks.sim.scene import build_model, plate_from_model

    env_cfg = ChopsticksEnvConfig(
        task=task, placement="grid", episode_length=episode_length, model_error=model_error
    )
    info = run_eval_policy(env_cfg, policy_path, trials, EVAL_START_SEED, batch_size)
    plate = plate_from_model(build_model(task))
    per_episode = info["per_episode"]
    seeds = [int(ep["seed"]) for ep in per_episode]
    episodes = info["episodes"]
    states = episodes[OBS_STATE].numpy().reshape(-1, STATE_DIM)
    keep = episodes["episode_index"].numpy() < trials
    return EvalResult(
        successes=[bool(ep["success"]) for ep in per_episode],
        seeds=seeds,
        object_xy=[plate.grid_xy(s).round(4).tolist() for s in seeds],
        states=states[keep],
    )


def replay_demonstrations(
    task: str,
    dataset_root: Path,
    trials: int = GRID_TRIALS,
    episode_length: int = DEFAULTS.episode_length,
    model_error: float = DEFAULTS.model_error,
) -> EvalResult:
    """Replay the actions of the first ``trials`` demonstrations open loop, with the object placed
    exactly where each demonstration had it (the paper's test of hardware repeatability). After
    the recorded actions the last target is held, as a robot holds its last command."""
    from lerobot.datasets import LeRobotDataset
    from lerobot.utils.constants import ACTION, OBS_STATE

    from lerobot_chopsticks.data.writer import read_episode_infos
    from lerobot_chopsticks.layout import OBJECT
    from lerobot_chopsticks.sim.env import ChopsticksEnv

    infos = read_episode_infos(dataset_root)[:trials]
    frames = LeRobotDataset(repo_id=dataset_root.name, root=dataset_root).hf_dataset.with_format("numpy")[:]
    episode_index, all_states, all_actions = frames["episode_index"], frames[OBS_STATE], frames[ACTION]
    env = ChopsticksEnv(
        task,
        model_error=model_error,
        model_error_seed=infos[0].model_error_seed,
        episode_length=episode_length,
    )
    successes, seeds, xys, states = [], [], [], []
    for index, info in enumerate(infos):
        rows = np.flatnonzero(episode_index == index)
        actions = all_actions[rows]
        xy = all_states[rows[0], OBJECT][:2]
        obs, _ = env.reset(seed=info.seed + REPLAY_SEED_OFFSET, options={"object_xy": xy})
        success, done, step = False, False, 0
        while not done:
            states.append(obs["agent_pos"])
            obs, _, terminated, truncated, step_info = env.step(actions[min(step, len(actions) - 1)])
            success, done, step = bool(step_info["is_success"]), terminated or truncated, step + 1
        successes.append(success)
        seeds.append(int(info.seed))
        xys.append(xy.round(4).tolist())
    env.close()
    return EvalResult(successes=successes, seeds=seeds, object_xy=xys, states=np.asarray(states))
