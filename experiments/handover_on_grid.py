"""Where a run's ensembles hand over to the k-NN on the Table I grid (issue #11).

Each ensemble row's checkpoint of a finished ``reproduce`` run rolled out again on the run's grid
trials (the same placements and episode seeds, 25 envs at a time, as ``reproduce`` evaluates), with
each episode's share of steps under k-NN control (exact per episode: ``run_eval_policy`` cuts each
env's record at its own episode's end). The successes must be the run's own, trial for trial; the
shares are grouped by what the ensemble and its BC row did on the trial.

    OMP_NUM_THREADS=1 python experiments/handover_on_grid.py --run outputs/full --rows ensemble ensemble_dart ensemble_dagger

Writes ``<run>/handover_on_grid.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from lerobot_chopsticks.reproduce.evaluate import EVAL_START_SEED, GRID_TRIALS
from lerobot_chopsticks.reproduce.pipeline import SCALES, eval_record, pretrained_path
from lerobot_chopsticks.reproduce.report import OBJECTS
from lerobot_chopsticks.reproduce.rows import ROWS

OUTCOMES = ("both succeed", "the ensemble rescues its BC", "the ensemble loses its BC's success", "both fail")


def outcome(ensemble: bool, bc: bool) -> str:
    return OUTCOMES[0 if ensemble and bc else 1 if ensemble else 2 if bc else 3]


def shares_by_outcome(shares: list[float], ensemble: list[bool], bc: list[bool]) -> dict:
    """Per outcome of a trial for the ensemble and its BC: the trials, their mean and largest share
    of steps on which the ensemble followed the k-NN."""
    groups: dict[str, list[float]] = {name: [] for name in OUTCOMES}
    for share, ours, theirs in zip(shares, ensemble, bc, strict=True):
        groups[outcome(ours, theirs)].append(share)
    return {
        name: {
            "trials": len(of_outcome),
            "mean_share": round(float(np.mean(of_outcome)), 4) if of_outcome else None,
            "max_share": round(float(np.max(of_outcome)), 4) if of_outcome else None,
        }
        for name, of_outcome in groups.items()
    }


def grid_shares(run: Path, row: str, obj: str, trials: int, episode_length: int) -> dict:
    from lerobot_chopsticks.envs import ChopsticksEnvConfig
    from lerobot_chopsticks.reproduce.evaluate import run_eval_policy

    env_cfg = ChopsticksEnvConfig(task=obj, placement="grid", episode_length=episode_length)
    info = run_eval_policy(env_cfg, pretrained_path(run, row, obj), trials, EVAL_START_SEED, GRID_TRIALS)
    return {"successes": [bool(ep["success"]) for ep in info["per_episode"]], "knn_share": info["knn_share"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, required=True, help="a finished `lerobot-chopsticks reproduce` output")
    p.add_argument(
        "--rows", nargs="+", default=["ensemble"], choices=sorted(k for k, row in ROWS.items() if row.parts)
    )
    a = p.parse_args()
    scale = SCALES[json.loads((a.run / "scale.json").read_text())["scale"]]
    summary: dict = {}
    for row in a.rows:
        bc_row = ROWS[row].parts[0]
        summary[row] = {}
        for obj in OBJECTS:
            run_eval = json.loads(eval_record(a.run, row, obj).read_text())["successes"]
            bc_eval = json.loads(eval_record(a.run, bc_row, obj).read_text())["successes"]
            again = grid_shares(a.run, row, obj, scale.trials, scale.episode_length)
            summary[row][obj] = {
                "same_successes_as_the_run": again["successes"] == run_eval,
                "knn_share_median": round(float(np.median(again["knn_share"])), 4),
                **shares_by_outcome(again["knn_share"], again["successes"], bc_eval),
                "knn_share": [round(s, 4) for s in again["knn_share"]],
            }
            print(row, obj, {k: v for k, v in summary[row][obj].items() if k != "knn_share"}, flush=True)
    (a.run / "handover_on_grid.json").write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
