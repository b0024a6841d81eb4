"""Which demonstrations the scripted expert fails, by the sticks' heading at the grasp and by the object's y (issue #11).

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
from common.rollouts import report

from lerobot_chopsticks.layout import OBJECT
from lerobot_chopsticks.sim.env import ChopsticksEnv
from lerobot_chopsticks.sim.expert import ScriptedExpert

HEADING_BINS_DEG = (0, 5, 10, 15, 20, 30)
SIGNED_HEADING_BINS_DEG = (-30, -20, -10, 0, 10, 20, 30)
OBJECT_Y_BINS = tuple(np.linspace(-0.08, 0.08, 9))  # m, the random placements' range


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
    failed, heading, object_y = [], [], []
    for seed in range(max(kept) + 1):
        obs, _ = env.reset(seed=seed)
        expert.reset(seed)  # the episode's style, as the collector draws it
        heading.append(np.degrees(expert.heading(obs["agent_pos"][OBJECT])))
        object_y.append(obs["agent_pos"][OBJECT][1])
        failed.append(seed not in kept)
    env.close()
    failed, heading, object_y = np.array(failed), np.array(heading), np.array(object_y)

    def by(values: np.ndarray, edges, key: str) -> list[dict]:
        rows = []
        for lo, hi in itertools.pairwise(edges):
            m = (values >= lo) & (values < hi)
            rows.append(
                {key: [round(lo, 3), round(hi, 3)], "episodes": int(m.sum()), "failed": int(failed[m].sum())}
            )
        return rows

    signed, heading = heading, np.abs(heading)
    bins = by(heading, HEADING_BINS_DEG, "abs_heading_deg")
    result = {
        "data": str(args.data),
        "episodes": len(failed),
        "failed": int(failed.sum()),
        "median_abs_heading_deg": {
            "kept": float(np.median(heading[~failed])),
            "failed": float(np.median(heading[failed])),
        },
        "by_heading": bins,
        "by_signed_heading": by(signed, SIGNED_HEADING_BINS_DEG, "heading_deg"),
        "by_object_y": by(object_y, OBJECT_Y_BINS, "object_y_m"),
    }
    report(result, args.out)


if __name__ == "__main__":
    main()
