"""The training path against the bare loop over the same network, in one process (issue #28).

For one ``lerobot-train`` config (default ``configs/bc_objc_noise.json``, the paper scale's BC) on
one dataset, steps per second of

- the bare loop: the config's policy (``make_policy``, the same network, loss and noise) and Adam
  at the config's learning rate, on random batches of the batch size from the whole dataset
  pre-processed once into tensors (the frame transform included): nothing but the update;
- ``lerobot-chopsticks train`` (:mod:`lerobot_chopsticks.training.train`): LeRobot's sampler,
  loader, pre-processor, ``update_policy`` and logging over the frames in memory;
- ``lerobot-train`` itself (its ``train``), the same config, fewer steps (it is the slow one).

Each trainer runs twice, ``--short`` and ``--steps`` steps, in this process: the difference cancels
the start-up (imports, dataset and policy construction), as a long training amortises it. The
ratios to the bare loop are printed; the issue's goal is >= 0.5 for the in-memory trainer.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_train.py --root outputs/full/data/cube \
        --repo-id local/chopsticks_cube [--config bc_objc_noise] [--steps 2000] [--short 200] \
        [--lerobot-steps 200] [--out bench_train.json]

Without ``--root``, a synthetic dataset of ``--episodes`` x 500 frames (tests/policy_helpers.py).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]


def train_config(config: Path, root: Path, repo_id: str, steps: int, out: Path):
    """The ``TrainPipelineConfig`` of ``config`` on the dataset, ``steps`` steps, no checkpoint."""
    import draccus
    from lerobot.configs.train import TrainPipelineConfig

    args = [
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={root}",
        f"--steps={steps}",
        f"--output_dir={out}",
        "--save_checkpoint=false",
        f"--log_freq={steps}",
    ]
    return draccus.parse(config_class=TrainPipelineConfig, config_path=config, args=args)


def timed(fn, *args) -> float:
    start = time.perf_counter()
    fn(*args)
    return time.perf_counter() - start


def trainer_steps_per_s(train, config: Path, root: Path, repo_id: str, short: int, steps: int) -> dict:
    """Steps/s of ``train(cfg)`` from two runs of ``short`` and ``steps`` steps (start-up cancels)."""
    with tempfile.TemporaryDirectory() as tmp:
        runs = [
            timed(train, train_config(config, root, repo_id, n, Path(tmp) / str(n))) for n in (short, steps)
        ]
    return {"steps": [short, steps], "wall_s": runs, "steps_per_s": (steps - short) / (runs[1] - runs[0])}


def bare_loop_steps_per_s(config: Path, root: Path, repo_id: str, steps: int) -> float:
    """The config's policy updated by a bare Adam loop on random batches from pre-processed tensors."""
    from lerobot.datasets.factory import make_dataset
    from lerobot.policies import make_policy, make_pre_post_processors
    from lerobot.utils.constants import ACTION, OBS_STATE

    from lerobot_chopsticks.training.memory import InMemoryFrames

    cfg = train_config(config, root, repo_id, steps, Path(tempfile.gettempdir()) / "unused")
    cfg.validate()
    dataset = make_dataset(cfg)
    frames = InMemoryFrames(dataset)
    policy = make_policy(cfg.policy, ds_meta=dataset.meta)
    preprocessor, _ = make_pre_post_processors(cfg.policy, dataset_stats=dataset.meta.stats)
    everything = preprocessor(frames.__getitems__(list(range(len(frames)))))
    states, actions = everything[OBS_STATE], everything[ACTION]
    optimizer = torch.optim.Adam(policy.parameters(), lr=cfg.optimizer.lr)
    policy.train()
    start = time.perf_counter()
    for _ in range(steps):
        rows = torch.randint(len(states), (cfg.batch_size,))
        loss, _ = policy.forward({OBS_STATE: states[rows], ACTION: actions[rows]})
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--root", type=Path, help="a LeRobotDataset (default: a synthetic one)")
    parser.add_argument("--repo-id", default="local/chopsticks")
    parser.add_argument("--episodes", type=int, default=40, help="synthetic episodes without --root")
    parser.add_argument("--config", default="bc_objc_noise", help="configs/<name>.json")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--short", type=int, default=200)
    parser.add_argument("--lerobot-steps", type=int, default=200, help="lerobot-train's longer run (0: skip)")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()

    from lerobot.scripts import lerobot_train

    import lerobot_policy_chopsticks  # noqa: F401  (registers the plugin's policies)
    from lerobot_chopsticks.training.train import train

    torch.set_num_threads(1)  # as the pipeline's workers: one process per core
    logging.disable(logging.INFO)
    config = ROOT / "configs" / f"{args.config}.json"
    with tempfile.TemporaryDirectory() as tmp:
        root, repo_id = args.root, args.repo_id
        if root is None:
            sys.path.insert(0, str(ROOT / "tests"))
            from policy_helpers import make_dataset

            root = Path(tmp) / "synthetic"
            repo_id = make_dataset(root, n_episodes=args.episodes, length=500, environment_state=True).repo_id
        bare = bare_loop_steps_per_s(config, root, repo_id, args.steps)
        found = {"config": args.config, "root": str(root), "bare_loop_steps_per_s": bare}
        found["in_memory"] = trainer_steps_per_s(train, config, root, repo_id, args.short, args.steps)
        if args.lerobot_steps:
            short = max(1, args.lerobot_steps // 4)
            found["lerobot_train"] = trainer_steps_per_s(
                lerobot_train.train, config, root, repo_id, short, args.lerobot_steps
            )
    print(f"{args.config} on {root}, one torch thread, steps/s and ratio to the bare loop (goal >= 0.5):")
    print(f"  bare loop                   {bare:8.1f}")
    for key, label in (("in_memory", "lerobot-chopsticks train"), ("lerobot_train", "lerobot-train")):
        if key in found:
            rate = found[key]["steps_per_s"]
            found[key]["ratio_to_bare"] = rate / bare
            print(f"  {label:27} {rate:8.1f}   {rate / bare:.2f}")
    if args.out:
        args.out.write_text(json.dumps(found, indent=2))


if __name__ == "__main__":
    main()
