"""The DAgger rows of a finished ``reproduce --extra_agents='[dagger]'`` run against their own round
0 (BC+ObjC of the same training seeds), with the agent as the unit: each row's mean over agents and
trials with its interval, and rliable's probability of improvement between the rows.

    MUJOCO_GL=egl .venv/bin/python experiments/dagger_rows.py --run outputs/full5 \
        --evaluate 1001 1002 1003 1004 --out docs/results/full_dagger

``--evaluate`` first runs the run's BC+ObjC agents of those seeds on the grid again, as its eval
stage does (record and stage record replaced): for a run resumed from another machine's records,
whose BC+ObjC evaluations are not of the agents its DAgger chains started from.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lerobot_chopsticks.reproduce.jobs import Stages
from lerobot_chopsticks.reproduce.pipeline import SCALES, evaluate, load_records
from lerobot_chopsticks.reproduce.report import OBJECTS, matrices, table_markdown, table_rows
from lerobot_chopsticks.reproduce.rows import ROWS
from lerobot_chopsticks.reproduce.seed_stats import probability_of_improvement
from lerobot_chopsticks.seeds import training_seeds

KEYS = ("bc_objc_dagger", "ensemble_dagger", "bc_objc", "knn_objc")  # first a row the paper lacks
PAIRS = (
    ("bc_objc_dagger", "bc_objc"),
    ("ensemble_dagger", "bc_objc_dagger"),
    ("ensemble_dagger", "bc_objc"),
    ("ensemble_dagger", "knn_objc"),
)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, required=True)
    p.add_argument("--evaluate", nargs="*", type=int, default=[], help="BC+ObjC seeds to evaluate again")
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args()
    scale_name = json.loads((a.run / "scale.json").read_text())["scale"]
    scale, stages = SCALES[scale_name], Stages(a.run)
    for seed in a.evaluate:
        for obj in OBJECTS:
            name = f"eval:bc_objc:{obj}:{seed}"
            stages.record(name).unlink(missing_ok=True)  # done from the other machine's agent
            stages.run(name, lambda obj=obj, seed=seed: evaluate(a.run, "bc_objc", obj, scale, seed))
    records = load_records(a.run, list(KEYS), training_seeds(scale.seeds))
    rows = table_rows(records, tuple(ROWS[key] for key in KEYS))
    improvement = {
        f"{x} > {y}": probability_of_improvement(matrices(records, x), matrices(records, y)) for x, y in PAIRS
    }
    a.out.mkdir(parents=True, exist_ok=True)
    found = {"run": str(a.run), "rows": rows, "probability_of_improvement": improvement}
    (a.out / "dagger_rows.json").write_text(json.dumps(found, indent=2))
    print(table_markdown(rows))
    for pair, value in improvement.items():
        print(pair, value)


if __name__ == "__main__":
    main()
