"""Success per grid column (the object's y) of a reproduce run's evaluations, and two runs compared.

    .venv/bin/python experiments/grid_columns.py outputs/full [--before docs/results/full] [--rows bc_objc_noise ensemble]

The heatmaps show the same per cell; this prints the columns (20 trials each at 100 trials per
object), where the second paper-scale run's cube failures were (issue #11), and with ``--before``
the pooled successes of each row in both runs with a two-sided Fisher test.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.stats import fisher_exact

from lerobot_chopsticks.layout import GRID, grid_cell
from lerobot_chopsticks.reproduce.pipeline import eval_record
from lerobot_chopsticks.reproduce.report import OBJECTS
from lerobot_chopsticks.reproduce.rows import TABLE_I


def load(run: Path, row: str, obj: str) -> dict:
    return json.loads(eval_record(run, row, obj).read_text())


def columns(result: dict) -> list[str]:
    """'k/n' per grid column, from the robot's right (y < 0) to its left."""
    cols = np.array([grid_cell(seed)[1] for seed in result["seeds"]])
    ok = np.array(result["successes"])
    # Column index runs along +y, as in Plate.grid_xy.
    return [f"{ok[cols == c].sum()}/{(cols == c).sum()}" for c in range(GRID)]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=Path)
    p.add_argument("--before", type=Path, default=None, help="an earlier run to compare with")
    p.add_argument("--rows", nargs="+", default=[row.key for row in TABLE_I if row.key != "replay"])
    args = p.parse_args()
    for row in args.rows:
        for obj in OBJECTS:
            now = load(args.run, row, obj)
            line = f"{row:14s} {obj:7s} y -> +: {' '.join(columns(now))}"
            if args.before:
                then = load(args.before, row, obj)
                k1, n1, k0, n0 = (
                    sum(now["successes"]),
                    len(now["successes"]),
                    sum(then["successes"]),
                    len(then["successes"]),
                )
                p_value = fisher_exact([[k1, n1 - k1], [k0, n0 - k0]]).pvalue
                line += f" | {k1}/{n1} vs before {k0}/{n0} (p = {p_value:.2g}); before by column: {' '.join(columns(then))}"
            print(line)


if __name__ == "__main__":
    main()
