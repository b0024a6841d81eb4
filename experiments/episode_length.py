"""How long a trial must last: the step at which each agent of a finished run succeeds, on
validation placements, and each row's success rate had the time limit been shorter.

A trial's first ``L`` steps do not depend on the limit, so one evaluation at the run's own limit
gives the success rate under every shorter limit exactly (a success at step ``s`` counts under
``L`` iff ``s <= L``). LeRobot's evaluation steps a batch until its last trial ends, so an
evaluation's cost grows with the limit: this is the measurement that chooses a scale's
``episode_length`` (issue 28: the quick run within 10 minutes).

    MUJOCO_GL=egl .venv/bin/python experiments/episode_length.py --run outputs/quick \
        --out docs/results/explorations/episode_length_quick.json

Placements: uniform random, seeds ``VALIDATION_START_SEED + 50 000 ..`` (never the grid), the
same for every agent; each row's agents of the training seeds given.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from lerobot_chopsticks.reproduce.pipeline import SCALES, pretrained_path
from lerobot_chopsticks.reproduce.report import OBJECTS
from lerobot_chopsticks.reproduce.rows import ROWS
from lerobot_chopsticks.seeds import TRAINING_SEED, VALIDATION_START_SEED

START_SEED = VALIDATION_START_SEED + 50_000  # this experiment's own validation placements


def success_steps(run: Path, row: str, obj: str, seed: int, trials: int, episode_length: int) -> dict:
    """Each trial's outcome and its length in steps (a success ends the trial)."""
    import torch

    from lerobot_chopsticks.envs import ChopsticksEnvConfig
    from lerobot_chopsticks.reproduce.evaluate import run_eval_policy

    torch.set_num_threads(1)
    env_cfg = ChopsticksEnvConfig(task=obj, placement="random", episode_length=episode_length)
    path = None if row == "expert" else pretrained_path(run, row, obj, seed)
    info = run_eval_policy(env_cfg, path, trials, START_SEED, trials)
    frames = np.bincount(info["episodes"]["episode_index"].numpy(), minlength=trials)[:trials]
    return {
        "row": row,
        "object": obj,
        "training_seed": seed,
        "successes": [bool(ep["success"]) for ep in info["per_episode"]],
        "steps": (frames - 1).tolist(),  # LeRobot's episode data keeps the last observation too
    }


def summary(results: list[dict], limits: list[int]) -> dict:
    """Per row: the success steps' quantiles and the success rate (%) under each limit."""
    by_row: dict[str, list[dict]] = {}
    for r in results:
        by_row.setdefault(r["row"], []).append(r)
    out = {}
    for row, rs in by_row.items():
        steps = np.array([s for r in rs for s in r["steps"]])
        ok = np.array([o for r in rs for o in r["successes"]])
        won = steps[ok]
        out[row] = {
            "trials": int(ok.size),
            "success_steps": {
                q: int(np.percentile(won, p)) if won.size else None
                for q, p in (("p50", 50), ("p95", 95), ("p99", 99), ("max", 100))
            },
            "success_rate_at_limit": {
                str(limit): round(100 * float(np.mean(ok & (steps <= limit))), 1) for limit in limits
            },
        }
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, required=True, help="a finished `lerobot-chopsticks reproduce` output")
    p.add_argument("--rows", nargs="+", default=[k for k, row in ROWS.items() if k != "replay"])
    p.add_argument("--seeds", nargs="+", type=int, default=[TRAINING_SEED])
    p.add_argument("--trials", type=int, default=25)
    p.add_argument("--limits", nargs="+", type=int, default=[500, 600, 700, 800, 900, 1000])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args()
    scale = SCALES[json.loads((a.run / "scale.json").read_text())["scale"]]
    rows = [row for row in a.rows if row == "expert" or (a.run / "train" / row).is_dir()]
    jobs = [
        (a.run, row, obj, seed, a.trials, scale.episode_length)
        for row in rows
        for obj in OBJECTS
        for seed in ([TRAINING_SEED] if ROWS[row].single_agent else a.seeds)
    ]
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(a.workers, mp_context=context) as pool:
        results = list(pool.map(success_steps, *zip(*jobs, strict=True)))
    found = {
        "command": "experiments/episode_length.py " + " ".join(f"{k}={v}" for k, v in vars(a).items()),
        "episode_length": scale.episode_length,
        "start_seed": START_SEED,
        "summary": summary(results, [limit for limit in a.limits if limit <= scale.episode_length]),
        "trials": results,
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(found, indent=1))
    for row, s in found["summary"].items():
        print(row, s["success_steps"], s["success_rate_at_limit"])


if __name__ == "__main__":
    main()
