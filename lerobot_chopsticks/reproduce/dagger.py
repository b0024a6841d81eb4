"""``lerobot-chopsticks dagger --task=cube --output_dir=DIR --rounds=N --episodes_per_round=M``:
DAgger (Ross et al. 2011) with the scripted expert as the interactive teacher.

Round 0 trains the agent (``--config``, default BC+ObjC) on the demonstrations. Round r >= 1
rolls out the agent of round r-1 through LeRobot's ``eval_policy`` (lerobot-eval's processors)
on M random placements with seeds ``DAGGER_START_SEED + r * ROUND_SEEDS + i`` (``aggregate.py``: clear of
the demonstrations' 0.., the Table I grid's 100000.. and the validation 200000..); the mean-style
expert, run in shadow over each rollout's states, labels every visited state (its action is
recorded, never executed); all episodes, failed ones too, are appended to the aggregate and a
new agent is trained from scratch on it with ``lerobot-train``.

Stages, resumable as ``reproduce``'s (records in ``DIR/stages``; a finished one is skipped):

- ``demos``      ``DIR/data/round_0``: collected (``--demos=N``) or copied (``--demos=PATH``)
- ``train:r``    ``DIR/train/round_r``, trained on ``DIR/data/round_r``
- ``rollout:r``  ``DIR/data/round_r`` = ``DIR/data/round_{r-1}`` + the relabelled rollouts of agent r-1
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from lerobot_chopsticks.reproduce.aggregate import ROUND_SEEDS, aggregate
from lerobot_chopsticks.reproduce.jobs import Stages, worker_pool
from lerobot_chopsticks.reproduce.pipeline import CONFIGS_DIR, SCALES, dataset_frames

SETTINGS = "dagger.json"  # the run's settings in DIR; a rerun must match them (but rounds)


FULL = SCALES["full"]


@dataclass
class DaggerConfig:
    """DAgger with the scripted expert as the teacher; resumable."""

    # cube, ball20 or ball14
    task: str
    # output directory (resumable)
    output_dir: Path
    # DAgger rounds after round 0 (>= 1)
    rounds: int
    # agent rollouts labelled per round
    episodes_per_round: int
    # the agent's lerobot-train config
    config: Path = CONFIGS_DIR / "bc_objc.json"
    # lerobot-train steps per round
    steps: int = FULL.bc_steps
    # demonstrations to collect (seeds 0..) or an existing dataset root
    demos: str = str(FULL.demos)
    # rollout time limit in steps at 100 Hz
    episode_length: int = FULL.episode_length
    # collection processes
    workers: int = min(2, os.cpu_count() or 1)


def data_dir(out: Path, round_index: int) -> Path:
    return out / "data" / f"round_{round_index}"


def checkpoint(out: Path, round_index: int) -> Path:
    return out / "train" / f"round_{round_index}" / "checkpoints" / "last" / "pretrained_model"


def repo_id(task: str) -> str:
    return f"local/chopsticks_{task}_dagger"


# --------------------------------------------------------------------------------------- stages
def demos(out: Path, cfg: DaggerConfig) -> dict:
    from lerobot_chopsticks.data.collect import CollectEnvConfig, collect_dataset

    target = data_dir(out, 0)
    if cfg.demos.isdigit():
        env_cfg = CollectEnvConfig(task=cfg.task)
        result = collect_dataset(env_cfg, int(cfg.demos), target, repo_id(cfg.task), cfg.workers)
        print(result.report())
        print(result.holds())
    else:
        shutil.copytree(cfg.demos, target)
    return {"labels": dataset_frames(target)}


def train(out: Path, cfg: DaggerConfig, round_index: int, pool: ProcessPoolExecutor) -> dict:
    """A new agent, from scratch, on the aggregate of round ``round_index``."""
    from lerobot_chopsticks.reproduce.pipeline import lerobot_train_args, run_training

    train_args = lerobot_train_args(
        cfg.config.resolve(),
        data_dir(out, round_index),
        repo_id(cfg.task),
        out / "train" / f"round_{round_index}",
        f"dagger_{cfg.task}_round{round_index}",
        cfg.steps,
    )
    log = out / "logs" / f"train_round_{round_index}.log"
    return pool.submit(run_training, train_args, log, checkpoint(out, round_index)).result()


def rollout(out: Path, cfg: DaggerConfig, round_index: int) -> dict:
    """Round ``round_index``'s aggregate: the previous one plus the labelled rollouts of its agent."""
    return aggregate(
        cfg.task,
        checkpoint(out, round_index - 1),
        data_dir(out, round_index - 1),
        data_dir(out, round_index),
        repo_id(cfg.task),
        round_index,
        cfg.episodes_per_round,
        cfg.episode_length,
    )


# --------------------------------------------------------------------------------------- driver
def _check_arguments(cfg: DaggerConfig) -> str | None:
    """What is wrong with the arguments, or None."""
    from lerobot_chopsticks.data.writer import check_appendable, is_dataset, task_string

    try:
        task_string(cfg.task)
    except ValueError as err:
        return str(err)
    if cfg.rounds < 1 or cfg.steps < 1:
        return "rounds and steps must be at least 1"
    if not 1 <= cfg.episodes_per_round <= ROUND_SEEDS:
        return f"episodes_per_round must be between 1 and {ROUND_SEEDS} (the seeds of one round)"
    if cfg.episode_length < 2:
        return "episode_length must be at least 2"
    if not cfg.config.is_file():
        return f"config={cfg.config}: no such file"
    if cfg.demos.isdigit():
        return None if int(cfg.demos) >= 1 else "demos must be a count of at least 1 or a dataset"
    if not is_dataset(Path(cfg.demos)):
        return f"demos={cfg.demos}: neither a count nor a LeRobotDataset (no meta/info.json)"
    from lerobot.datasets import LeRobotDatasetMetadata

    try:
        meta = LeRobotDatasetMetadata(repo_id(cfg.task), root=cfg.demos)
        check_appendable(meta, None, cfg.task, Path(cfg.demos))
    except ValueError as err:
        return f"demos={cfg.demos}: {err}"
    return None


def _check_settings(out: Path, cfg: DaggerConfig) -> str | None:
    """Record the settings of a new run; for a resumed one, say how they differ (but rounds)."""
    keys = ("task", "episodes_per_round", "config", "steps", "demos", "episode_length")
    settings = {key: str(getattr(cfg, key)) for key in keys}
    path = out / SETTINGS
    if not path.is_file():
        out.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(settings, indent=2))
        return None
    before = json.loads(path.read_text())
    changed = [f"{k} {before.get(k)} -> {v}" for k, v in settings.items() if before.get(k) != v]
    if changed:
        return f"{out} is a DAgger run with other settings ({'; '.join(changed)}); use another output_dir"
    return None


def run(cfg: DaggerConfig) -> int:
    error = _check_arguments(cfg) or _check_settings(cfg.output_dir, cfg)
    if error is not None:
        print(error, file=sys.stderr)
        return 2
    out = cfg.output_dir
    stages = Stages(out)
    with worker_pool(1) as pool:
        stages.run("demos", lambda: demos(out, cfg), [data_dir(out, 0)])
        stages.run("train:0", lambda: train(out, cfg, 0, pool), [out / "train" / "round_0"])
        print(f"round 0: {dataset_frames(data_dir(out, 0))} labels (demonstrations)", flush=True)
        for r in range(1, cfg.rounds + 1):
            stages.run(f"rollout:{r}", lambda r=r: rollout(out, cfg, r), [data_dir(out, r)])
            stages.run(f"train:{r}", lambda r=r: train(out, cfg, r, pool), [out / "train" / f"round_{r}"])
            done = json.loads(stages.record(f"rollout:{r}").read_text())
            print(
                f"round {r}: {done['labels']} labels (+{done['new_labels']}), rollout success of agent "
                f"{r - 1}: {done['successes']}/{done['episodes']} ({done['success_rate']:.0f} %)",
                flush=True,
            )
    print(f"agent of round {cfg.rounds}: {checkpoint(out, cfg.rounds)}")
    return 0
