"""Paper Fig. 5 on gymnasium MuJoCo tasks: BC without vs. with state-noise injection.

    .venv/bin/python experiments/noise_gym.py --size quick --out outputs/noise_gym
    .venv/bin/python experiments/noise_gym.py --size quick --validate 0.01,0.1,1 --noise-scales std,var,unit

``--validate`` repeats the experiment once per noise definition and eta on validation agent
seeds (100, 101, ...) and validation episodes (env seeds 20000, ...), disjoint from the
reported ones, and prints the mean return per task: that, not the reported results, is how
``ETA`` was chosen. ``--demos N`` regenerates N demonstrations per task with its expert
instead of the CS285 data as given. The analytic tasks: ``--tasks InvertedPendulum-v5 ...``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lerobot_chopsticks.noise_gym.bc import NOISE_SCALES
from lerobot_chopsticks.noise_gym.cs285 import REFERENCE_DIR
from lerobot_chopsticks.noise_gym.experiment import DEMOS, PRESETS, TASKS, run_noise_experiment

VALIDATION_SEED_OFFSET = 100
VALIDATION_EVAL_SEED_OFFSET = 20_000


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--size", choices=sorted(PRESETS), default="quick")
    parser.add_argument("--out", type=Path, default=Path("outputs/noise_gym"))
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--demos", type=int, help="expert episodes per task (default: the data as given)")
    parser.add_argument("--noise-scale", choices=NOISE_SCALES, default="std")
    parser.add_argument("--validate", type=_floats, metavar="ETA,ETA,...")
    parser.add_argument(
        "--noise-scales", type=lambda s: s.split(","), default=["std"], help="with --validate"
    )
    parser.add_argument("--validation-seeds", type=int, default=3, help="agents per condition in --validate")
    parser.add_argument(
        "--reference", type=Path, default=REFERENCE_DIR, help="the CS285 experts' and data's folder"
    )
    args = parser.parse_args()
    kwargs = {
        **PRESETS[args.size],
        "tasks": args.tasks,
        "demos": DEMOS if args.demos is None else args.demos,
        "reference_dir": args.reference,
    }
    if args.validate is None:
        summary = run_noise_experiment(args.out, noise_scale=args.noise_scale, **kwargs)
        print(json.dumps({t: _brief(r) for t, r in summary["tasks"].items()}, indent=2))
        print(
            f"wrote {args.out / 'noise_gym.json'} and {args.out / 'noise_gym.png'} in {summary['wall_s']} s"
        )
        return
    table = {}
    for scale in args.noise_scales:
        for eta in args.validate:
            table[scale, eta] = run_noise_experiment(
                args.out / f"{scale}_eta_{eta:g}",
                **{**kwargs, "n_seeds": args.validation_seeds, "eta": eta, "noise_scale": scale},
                seed_offset=VALIDATION_SEED_OFFSET,
                eval_seed_offset=VALIDATION_EVAL_SEED_OFFSET,
            )["tasks"]
    for task in args.tasks:
        first = next(iter(table.values()))[task]
        if first["agents"] is None:
            print(f"{task}: {first['demos']}, no agents")
            continue
        noisy = ", ".join(f"{s} eta={e:g}: {t[task]['mean_with_noise']:.1f}" for (s, e), t in table.items())
        print(f"{task}: without noise {first['mean_without_noise']:.1f}; with noise {noisy}")


def _floats(text: str) -> list[float]:
    return [float(e) for e in text.split(",")]


def _brief(r: dict) -> dict:
    keys = ("demos", "eta", "expert_return_mean", "mean_without_noise", "std_without_noise")
    keys += ("mean_with_noise", "std_with_noise", "t", "p")
    return {k: r.get(k) for k in keys}


if __name__ == "__main__":
    main()
