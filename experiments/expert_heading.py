"""Which demonstrations the scripted expert fails, by the sticks' heading at the grasp (issue #11).

    .venv/bin/python experiments/expert_heading.py --data outputs/x/data/cube --task cube \
        --out outputs/x/expert_heading_cube.json

The collector keeps the successful episodes of seeds 0, 1, ... (``collect.py``), so the seeds below
the dataset's largest that it does not hold are the expert's failures. For every seed the style
(``expert.reset(seed)``) and the placement (``env.reset``) are drawn again, and the failure rate is
reported by the heading of the sticks (bearing of the object plus the style's yaw offset, which is
also the angle between the sticks and the cube's faces: the cube rests axis-aligned).
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from bc_study import report

from lerobot_chopsticks.layout import OBJECT
from lerobot_chopsticks.sim.env import ChopsticksEnv
from lerobot_chopsticks.sim.expert import ScriptedExpert

HEADING_BINS_DEG = (0, 5, 10, 15, 20, 30)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, required=True, help="a collected dataset root")
    p.add_argument("--task", default="cube")
    p.add_argument("--out", type=Path, default=None, help="JSON output")
    args = p.parse_args()

    episodes = pq.read_table(sorted((args.data / "meta" / "episodes").rglob("*.parquet")), columns=["seed"])
    kept = set(episodes.column("seed").to_pylist())
    env = ChopsticksEnv(args.task, placement="random")
    expert = ScriptedExpert(args.task)
    failed, heading = [], []
    for seed in range(max(kept) + 1):
        obs, _ = env.reset(seed=seed)
        expert.reset(seed)  # the episode's style, as the collector draws it
        heading.append(np.degrees(expert.heading(obs["agent_pos"][OBJECT])))
        failed.append(seed not in kept)
    env.close()
    failed, heading = np.array(failed), np.abs(np.array(heading))
    bins = []
    for lo, hi in itertools.pairwise(HEADING_BINS_DEG):
        m = (heading >= lo) & (heading < hi)
        bins.append({"abs_heading_deg": [lo, hi], "episodes": int(m.sum()), "failed": int(failed[m].sum())})
    result = {
        "data": str(args.data),
        "episodes": len(failed),
        "failed": int(failed.sum()),
        "median_abs_heading_deg": {
            "kept": float(np.median(heading[~failed])),
            "failed": float(np.median(heading[failed])),
        },
        "by_heading": bins,
    }
    report(result, args.out)


if __name__ == "__main__":
    main()
