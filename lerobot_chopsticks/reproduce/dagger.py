"""``lerobot-chopsticks dagger --task cube --out DIR --rounds N --episodes-per-round M``: DAgger
(Ross et al. 2011) with the scripted expert as the interactive teacher.

Round 0 trains the agent (``--config``, default BC+ObjC) on the demonstrations. Round r >= 1
rolls out the agent of round r-1 through LeRobot's ``eval_policy`` (lerobot-eval's processors)
on M random placements with seeds ``DAGGER_START_SEED + r * ROUND_SEEDS + i`` (clear of the
demonstrations' 0.., the Table I grid's 100000.. and the validation 200000..); the mean-style
expert, run in shadow over each rollout's states, labels every visited state (its action is
recorded, never executed); all episodes, failed ones too, are appended to the aggregate and a
new agent is trained from scratch on it with ``lerobot-train``.

Stages, resumable as ``reproduce``'s (records in ``DIR/stages``; a finished one is skipped):

- ``demos``      ``DIR/data/round_0``: collected (``--demos N``) or copied (``--demos PATH``)
- ``train:r``    ``DIR/train/round_r``, trained on ``DIR/data/round_r``
- ``rollout:r``  ``DIR/data/round_r`` = ``DIR/data/round_{r-1}`` + the relabelled rollouts of agent r-1
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import shutil
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from lerobot_chopsticks.reproduce.pipeline import CONFIGS_DIR, SCALES

DAGGER_START_SEED = 300_000
ROUND_SEEDS = 10_000  # seeds per round: at most this many episodes per round
SETTINGS = "dagger.json"  # the run's settings in DIR; a rerun must match them (but --rounds)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    full = SCALES["full"]
    parser.add_argument("--task", required=True, metavar="OBJECT", help="cube, ball20 or ball14")
    parser.add_argument("--out", type=Path, required=True, help="output directory (resumable)")
    parser.add_argument("--rounds", type=int, required=True, help="DAgger rounds after round 0 (>= 1)")
    parser.add_argument(
        "--episodes-per-round", type=int, required=True, help="agent rollouts labelled per round"
    )
    parser.add_argument(
        "--config", type=Path, default=CONFIGS_DIR / "bc_objc.json", help="the agent's lerobot-train config"
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=full.bc_steps,
        help=f"lerobot-train steps per round (default {full.bc_steps})",
    )
    parser.add_argument(
        "--demos",
        default=str(full.demos),
        metavar="PATH_OR_COUNT",
        help=f"demonstrations to collect (seeds 0..; default {full.demos}) or an existing dataset root",
    )
    parser.add_argument(
        "--episode-length",
        type=int,
        default=full.episode_length,
        help=f"rollout time limit in steps at 100 Hz (default {full.episode_length})",
    )
    parser.add_argument(
        "--workers", type=int, default=min(2, os.cpu_count() or 1), help="collection processes"
    )


def data_dir(out: Path, round_index: int) -> Path:
    return out / "data" / f"round_{round_index}"


def checkpoint(out: Path, round_index: int) -> Path:
    return out / "train" / f"round_{round_index}" / "checkpoints" / "last" / "pretrained_model"


def round_seed(round_index: int, episode: int) -> int:
    return DAGGER_START_SEED + round_index * ROUND_SEEDS + episode


def repo_id(task: str) -> str:
    return f"local/chopsticks_{task}_dagger"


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


# --------------------------------------------------------------------------------------- stages
def demos(out: Path, args: argparse.Namespace) -> dict:
    from lerobot_chopsticks.cli import main as cli_main

    target = data_dir(out, 0)
    if args.demos.isdigit():
        argv = ["collect", "--task", args.task, "--episodes", args.demos, "--workers", str(args.workers)]
        if cli_main([*argv, "--root", str(target), "--repo-id", repo_id(args.task)]) != 0:
            raise RuntimeError(f"collecting demonstrations of {args.task} failed")
    else:
        shutil.copytree(args.demos, target)
    return {"labels": _labels(target)}


def train(out: Path, args: argparse.Namespace, round_index: int, pool: ProcessPoolExecutor) -> dict:
    """A new agent, from scratch, on the aggregate of round ``round_index``."""
    from lerobot_chopsticks.reproduce.pipeline import lerobot_train_args, run_lerobot_train

    train_args = lerobot_train_args(
        args.config.resolve(),
        data_dir(out, round_index),
        repo_id(args.task),
        out / "train" / f"round_{round_index}",
        f"dagger_{args.task}_round{round_index}",
        args.steps,
    )
    log = out / "logs" / f"train_round_{round_index}.log"
    return pool.submit(run_lerobot_train, train_args, log, checkpoint(out, round_index)).result()


def rollout(out: Path, args: argparse.Namespace, round_index: int) -> dict:
    """Roll out the agent of the previous round, label its states, append them to a copy of the
    previous aggregate."""
    from lerobot_chopsticks.data.trajectory import validate_trajectory
    from lerobot_chopsticks.data.writer import write_dataset
    from lerobot_chopsticks.envs import ChopsticksEnvConfig
    from lerobot_chopsticks.layout import FPS
    from lerobot_chopsticks.reproduce.evaluate import GRID_TRIALS, run_eval_policy

    env_cfg = ChopsticksEnvConfig(task=args.task, placement="random", episode_length=args.episode_length)
    info = run_eval_policy(
        env_cfg,
        checkpoint(out, round_index - 1),
        args.episodes_per_round,
        round_seed(round_index, 0),
        GRID_TRIALS,
    )
    trajectories = relabelled(info, args.task, round_index, env_cfg.model_error_seed)
    target = data_dir(out, round_index)
    shutil.copytree(data_dir(out, round_index - 1), target)
    summary = write_dataset(
        [validate_trajectory(t, FPS) for t in trajectories], target, repo_id(args.task), args.task, "append"
    )
    successes = sum(t.info.success for t in trajectories)
    return {
        "episodes": len(trajectories),
        "successes": successes,
        "success_rate": 100.0 * successes / len(trajectories),
        "new_labels": summary.frames_written,
        "labels": summary.total_frames,
    }


def _labels(root: Path) -> int:
    return json.loads((root / "meta" / "info.json").read_text())["total_frames"]


# --------------------------------------------------------------------------------------- driver
def _check_arguments(args: argparse.Namespace) -> str | None:
    """What is wrong with the arguments, or None."""
    from lerobot_chopsticks.data.writer import check_appendable, is_dataset, task_string

    try:
        task_string(args.task)
    except ValueError as err:
        return str(err)
    if args.rounds < 1 or args.steps < 1:
        return "--rounds and --steps must be at least 1"
    if not 1 <= args.episodes_per_round <= ROUND_SEEDS:
        return f"--episodes-per-round must be between 1 and {ROUND_SEEDS} (the seeds of one round)"
    if args.episode_length < 2:
        return "--episode-length must be at least 2"
    if not args.config.is_file():
        return f"--config {args.config}: no such file"
    if args.demos.isdigit():
        return None if int(args.demos) >= 1 else "--demos must be a count of at least 1 or a dataset"
    if not is_dataset(Path(args.demos)):
        return f"--demos {args.demos}: neither a count nor a LeRobotDataset (no meta/info.json)"
    from lerobot.datasets import LeRobotDatasetMetadata

    try:
        meta = LeRobotDatasetMetadata(repo_id(args.task), root=args.demos)
        check_appendable(meta, None, args.task, Path(args.demos))
    except ValueError as err:
        return f"--demos {args.demos}: {err}"
    return None


def _check_settings(out: Path, args: argparse.Namespace) -> str | None:
    """Record the settings of a new run; for a resumed one, say how they differ (but --rounds)."""
    keys = ("task", "episodes_per_round", "config", "steps", "demos", "episode_length")
    settings = {key: str(getattr(args, key)) for key in keys}
    path = out / SETTINGS
    if not path.is_file():
        out.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(settings, indent=2))
        return None
    before = json.loads(path.read_text())
    changed = [
        f"--{k.replace('_', '-')} {before.get(k)} -> {v}" for k, v in settings.items() if before.get(k) != v
    ]
    if changed:
        return f"{out} is a DAgger run with other settings ({'; '.join(changed)}); use another --out"
    return None


def run(args: argparse.Namespace) -> int:
    from lerobot_chopsticks.reproduce.pipeline import Stages, _init_worker

    error = _check_arguments(args) or _check_settings(args.out, args)
    if error is not None:
        print(error, file=sys.stderr)
        return 2
    out: Path = args.out
    stages = Stages(out)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=context, initializer=_init_worker) as pool:
        stages.run("demos", lambda: demos(out, args), [data_dir(out, 0)])
        stages.run("train:0", lambda: train(out, args, 0, pool), [out / "train" / "round_0"])
        print(f"round 0: {_labels(data_dir(out, 0))} labels (demonstrations)", flush=True)
        for r in range(1, args.rounds + 1):
            stages.run(f"rollout:{r}", lambda r=r: rollout(out, args, r), [data_dir(out, r)])
            stages.run(f"train:{r}", lambda r=r: train(out, args, r, pool), [out / "train" / f"round_{r}"])
            done = json.loads(stages.record(f"rollout:{r}").read_text())
            print(
                f"round {r}: {done['labels']} labels (+{done['new_labels']}), rollout success of agent "
                f"{r - 1}: {done['successes']}/{done['episodes']} ({done['success_rate']:.0f} %)",
                flush=True,
            )
    print(f"agent of round {args.rounds}: {checkpoint(out, args.rounds)}")
    return 0
