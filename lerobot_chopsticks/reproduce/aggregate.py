"""One DAgger round's data (Ross et al. 2011): an agent's rollouts, labelled by the scripted expert,
appended to the previous aggregate. Shared by ``lerobot-chopsticks dagger`` (:mod:`.dagger`) and
``reproduce``'s DAgger rows (:mod:`.pipeline`).

Round r's rollouts use the seeds ``DAGGER_START_SEED + r * ROUND_SEEDS + i``
(:mod:`lerobot_chopsticks.seeds`).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from lerobot_chopsticks.seeds import DAGGER_ROUND_SEEDS as ROUND_SEEDS
from lerobot_chopsticks.seeds import DAGGER_START_SEED


def round_seed(round_index: int, episode: int) -> int:
    return DAGGER_START_SEED + round_index * ROUND_SEEDS + episode


def relabelled(info: dict, task: str, round_index: int, model_error_seed: int) -> list:
    """The rollouts in ``info`` (``eval_policy``'s, with episode data) as trajectories whose
    actions are the mean-style expert's on every visited state. The expert acts on the states in
    order, so its phase counters follow the rollout; the last frame of an episode (the state
    after its final step, where the agent did not act) is left out."""
    from lerobot.utils.constants import OBS_STATE

    from lerobot_chopsticks.data.trajectory import EpisodeInfo, Trajectory, dagger_source
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    expert = ScriptedExpert(task, seed=None)
    frames = info["episodes"]
    index = frames["episode_index"].numpy()
    states = frames[OBS_STATE].numpy().astype(np.float64)
    trajectories = []
    for episode in info["per_episode"]:
        visited = states[index == episode["episode_ix"]][:-1]
        expert.reset(None)
        labels = np.array([expert.act(state) for state in visited])
        seed = int(episode["seed"])
        episode_info = EpisodeInfo(
            trajectory_id=f"{task}_dagger_round{round_index}_seed{seed}",
            object=task,
            placement="random",
            seed=seed,
            success=bool(episode["success"]),
            model_error_seed=model_error_seed,
            source=dagger_source(round_index),
        )
        trajectories.append(Trajectory(episode_info, visited, labels))
    return trajectories


def aggregate(
    task: str,
    agent: Path,
    previous: Path,
    target: Path,
    repo: str,
    round_index: int,
    episodes: int,
    episode_length: int,
) -> dict:
    """Roll out ``agent`` on ``episodes`` random placements (the seeds of ``round_index``), label its
    states with the expert, and write them to ``target``: a copy of the aggregate ``previous``
    with them appended. ``reproduce``'s DAgger rows call this too."""
    from lerobot_chopsticks.data.trajectory import validate_trajectory
    from lerobot_chopsticks.data.writer import write_dataset
    from lerobot_chopsticks.envs import ChopsticksEnvConfig
    from lerobot_chopsticks.layout import FPS
    from lerobot_chopsticks.reproduce.evaluate import GRID_TRIALS, run_eval_policy

    env_cfg = ChopsticksEnvConfig(task=task, placement="random", episode_length=episode_length)
    info = run_eval_policy(env_cfg, agent, episodes, round_seed(round_index, 0), GRID_TRIALS)
    trajectories = relabelled(info, task, round_index, env_cfg.model_error_seed)
    shutil.copytree(previous, target)
    summary = write_dataset([validate_trajectory(t, FPS) for t in trajectories], target, repo, task, "append")
    successes = sum(t.info.success for t in trajectories)
    return {
        "episodes": len(trajectories),
        "successes": successes,
        "success_rate": 100.0 * successes / len(trajectories),
        "new_labels": summary.frames_written,
        "labels": summary.total_frames,
    }
