"""Do DAgger's labels on the agent's states disagree with the demonstrations at neighbouring states? (issue #11)

    .venv/bin/python experiments/bc_study.py dagger --task cube --data outputs/x/data/cube_s2 [flags] \
        --rounds 1 --save outputs/x/dgs/dg.pt        # writes outputs/x/dgs/dg_data.npz
    .venv/bin/python experiments/dagger_label_conflict.py --data outputs/x/data/cube_s2 \
        --aggregate outputs/x/dgs/dg_data.npz

For every labelled rollout frame of the aggregate, the nearest demonstration frame (object-frame
state, each dimension divided by its spread over the demonstrations), and the gap between the two
actions: the position lead (action minus the state's tip position, mm), the orientation (deg) and
the opening (mrad). The baseline is the same gap between demonstration frames and their nearest
frame of another demonstration, by the same bins of distance.
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np
from common.demos import load_demos, to_frame
from common.rollouts import report
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from lerobot_chopsticks.layout import OPENING, POS, QUAT

DISTANCE_BINS = (0, 0.1, 0.2, 0.5, 1, np.inf)
BASELINE_FRAMES = 20_000
NEIGHBOURS = 30  # searched for the nearest frame of another demonstration


def action_gaps(a: np.ndarray, b: np.ndarray) -> dict[str, np.ndarray]:
    """Lead, orientation and opening gaps between two arrays of residual actions."""
    rotation = Rotation.from_quat(a[:, QUAT], scalar_first=True).inv() * Rotation.from_quat(
        b[:, QUAT], scalar_first=True
    )
    return {
        "lead_mm": 1e3 * np.linalg.norm(a[:, POS] - b[:, POS], axis=1),
        "orientation_deg": np.degrees(rotation.magnitude()),
        "opening_mrad": 1e3 * np.abs(a[:, OPENING] - b[:, OPENING]),
    }


def by_distance(distance: np.ndarray, gaps: dict[str, np.ndarray]) -> list[dict]:
    rows = []
    for lo, hi in itertools.pairwise(DISTANCE_BINS):
        m = (distance >= lo) & (distance < hi)
        if m.any():
            row = {"distance": [lo, float(hi)], "frames": int(m.sum())}
            row |= {
                k: [round(float(np.median(v[m])), 2), round(float(np.quantile(v[m], 0.9)), 2)]
                for k, v in gaps.items()
            }
            rows.append(row)
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, required=True, help="the demonstrations (a collected dataset root)")
    p.add_argument("--aggregate", type=Path, required=True, help="bc_study dagger --save's *_data.npz")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()

    demos = load_demos(args.data)
    aggregate = np.load(args.aggregate)
    n = len(demos.states)  # the aggregate starts with the demonstrations
    states, actions = (t.numpy() for t in to_frame(demos.states, demos.actions, "object"))
    new_states, new_actions = (
        t.numpy() for t in to_frame(aggregate["states"][n:], aggregate["actions"][n:], "object")
    )
    actions[:, POS] -= states[:, POS]  # the lead: the position command relative to the tip
    new_actions[:, POS] -= new_states[:, POS]
    scale = states.std(axis=0)
    scale[scale == 0] = 1.0
    tree = cKDTree(states / scale)

    distance, nearest = tree.query(new_states / scale)
    rollouts = by_distance(distance, action_gaps(new_actions, actions[nearest]))

    pick = np.random.default_rng(0).choice(n, min(BASELINE_FRAMES, n), replace=False)
    _, candidates = tree.query(states[pick] / scale, k=NEIGHBOURS)
    other = np.array(
        [
            next((j for j in row if demos.episode[j] != demos.episode[i]), row[-1])
            for row, i in zip(candidates, pick, strict=True)
        ]
    )
    base_distance = np.linalg.norm((states[pick] - states[other]) / scale, axis=1)
    baseline = by_distance(base_distance, action_gaps(actions[pick], actions[other]))
    report(
        {
            "rollout_frames": len(new_states),
            "rollout_distance_median": float(np.median(distance)),
            "demo_to_other_demo_distance_median": float(np.median(base_distance)),
            "gaps_median_p90": {
                "rollout_labels_vs_nearest_demo": rollouts,
                "demo_vs_nearest_other_demo": baseline,
            },
        },
        args.out,
    )


if __name__ == "__main__":
    main()
