"""Paper Fig. 5 on gymnasium MuJoCo tasks: BC without vs. with state-noise injection.

    .venv/bin/python experiments/noise_gym.py --size quick --out outputs/noise_gym
    .venv/bin/python experiments/noise_gym.py --size quick --validate 0.1,0.3,1 --out outputs/noise_gym_val

``--validate`` repeats the experiment once per eta on validation agent seeds (100, 101, ...)
and validation episodes (env seeds 20000, ...), disjoint from the reported ones, and prints
the mean return per task and eta: that, not the reported results, is how ``ETA`` was chosen.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lerobot_chopsticks.noise_gym.experiment import PRESETS, TASKS, run_noise_experiment

VALIDATION_SEED_OFFSET = 100
VALIDATION_EVAL_SEED_OFFSET = 20_000


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--size", choices=sorted(PRESETS), default="quick")
    parser.add_argument("--out", type=Path, default=Path("outputs/noise_gym"))
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--validate", type=lambda s: [float(e) for e in s.split(",")], metavar="ETA,ETA,...")
    parser.add_argument("--validation-seeds", type=int, default=3, help="agents per condition in --validate")
    args = parser.parse_args()
    preset = PRESETS[args.size]
    if args.validate is None:
        summary = run_noise_experiment(args.out, tasks=args.tasks, **preset)
        print(json.dumps({t: _brief(r) for t, r in summary["tasks"].items()}, indent=2))
        print(
            f"wrote {args.out / 'noise_gym.json'} and {args.out / 'noise_gym.png'} in {summary['wall_s']} s"
        )
        return
    table = {}
    for eta in args.validate:
        summary = run_noise_experiment(
            args.out / f"eta_{eta:g}",
            tasks=args.tasks,
            **{**preset, "n_seeds": args.validation_seeds, "eta": eta},
            seed_offset=VALIDATION_SEED_OFFSET,
            eval_seed_offset=VALIDATION_EVAL_SEED_OFFSET,
        )
        table[eta] = summary["tasks"]
    for task in args.tasks:
        baseline = table[args.validate[0]][task]["mean_without_noise"]
        noisy = ", ".join(f"eta={eta:g}: {table[eta][task]['mean_with_noise']:.2f}" for eta in args.validate)
        print(f"{task}: without noise {baseline:.2f}; with noise {noisy}")


def _brief(r: dict) -> dict:
    keys = ("n_demos", "eta", "expert_return_mean", "mean_without_noise", "std_without_noise")
    keys += ("mean_with_noise", "std_with_noise", "t", "p")
    return {k: r[k] for k in keys}


if __name__ == "__main__":
    main()
