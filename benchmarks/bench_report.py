"""Where the report stage of ``reproduce`` spends its time (issue 28: it must not grow with seeds).

Times Table I's tables (``write_table``: summaries, bootstrap intervals, claims) and the heatmaps
over a run's evaluation records (default: the committed paper-scale run), and the covariate-shift
query (``ShiftReference.shift``) against demonstrations of the paper's size on synthetic 8-D
trajectories (a run's demonstrations and rollout states are not committed): every rollout state
against the :data:`~lerobot_chopsticks.reproduce.shift.SAMPLE` the report now queries.

    .venv/bin/python benchmarks/bench_report.py [--run docs/results/full] [--rollout_states 150000]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def timed(fn, *args) -> tuple[float, object]:
    start = time.perf_counter()
    result = fn(*args)
    return time.perf_counter() - start, result


def trajectories(rng: np.random.Generator, episodes: int, steps: int, offset: float) -> np.ndarray:
    """(episodes * steps, 11) states whose object-centric pose follows smooth random walks."""
    pose = np.cumsum(rng.normal(scale=0.002, size=(episodes, steps, 8)), axis=1)
    pose += rng.normal(scale=0.05, size=(episodes, 1, 8)) + offset
    states = np.zeros((episodes * steps, 11))
    states[:, :8] = pose.reshape(-1, 8)
    states[:, 3] += 1.0  # a quaternion near the identity
    return states


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, default=Path("docs/results/full"))
    parser.add_argument("--demo_episodes", type=int, default=500, help="the paper scale's per object")
    parser.add_argument("--demo_steps", type=int, default=450, help="frames per demonstration")
    parser.add_argument("--rollout_states", type=int, default=150_000, help="100 trials of 1500 steps")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()

    from lerobot_chopsticks.reproduce.pipeline import load_records
    from lerobot_chopsticks.reproduce.report import plot_heatmaps, write_table
    from lerobot_chopsticks.reproduce.shift import SAMPLE, ShiftReference
    from lerobot_chopsticks.seeds import training_seeds

    scale = json.loads((args.run / "scale.json").read_text())
    rows = sorted(p.name for p in (args.run / "eval").iterdir() if p.is_dir())
    records = load_records(args.run, rows, training_seeds(scale["seeds"]))
    result = {"rows": rows}
    with tempfile.TemporaryDirectory() as tmp:
        result["table_s"] = timed(write_table, records, Path(tmp))[0]
        result["heatmaps_s"] = timed(plot_heatmaps, records, Path(tmp) / "heatmaps.png")[0]

    rng = np.random.default_rng(0)
    demos = trajectories(rng, args.demo_episodes, args.demo_steps, 0.0)
    rollouts = trajectories(rng, args.rollout_states // 1500, 1500, 0.01)
    result["reference_build_s"], reference = timed(ShiftReference, demos)
    result["shift_every_state_s"] = timed(reference.shift, rollouts, None)[0]
    result["shift_sample_s"] = timed(reference.shift, rollouts)[0]
    result["rollout_states"], result["sample"] = len(rollouts), SAMPLE
    for key, value in result.items():
        print(f"{key:24s} {value:.2f}" if isinstance(value, float) else f"{key:24s} {value}")
    if args.out:
        args.out.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
