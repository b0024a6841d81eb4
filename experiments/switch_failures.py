"""How an ensemble's parts fail on validation placements (issue #29, item 2): which signal a switch needs.

On validation the k-NN+ObjC alone beat every ensemble rule, and the BC agents often succeed where
it fails; a switch that beats both parts must see the k-NN's failures. This rolls a checkpoint out
on ``--episodes`` validation placements (env seeds 200 000, ..., never the grid) and classifies
each failure from the states it recorded:

- ``no close``: the opening never fell 20 mrad below its largest value (the sticks never closed);
- ``missed``: they closed, and the object never rose 5 mm;
- ``dropped``: the object rose 5 mm or more and the episode still failed;

and for every failure whether the tip had *stalled*: moved less than 1 mm over the last 500 steps.
With ``--data`` it counts instead the demonstrations that ever hold still as the ``stall`` switch
means it (tip within 1 mm and opening within 5 mrad over 25, 50 or 100 steps): the rule must not
fire where the expert would be; ``--frame object`` measures the tip relative to the object, in which
a held object keeps it still.

    cd experiments && OMP_NUM_THREADS=1 MUJOCO_GL=egl python switch_failures.py --object cube \
        --checkpoint RUN/train/knn_objc/cube/seed_1000/checkpoints/last/pretrained_model --episodes 100 \
        --out RUN/switch/failures_knn_cube.json
    cd experiments && python switch_failures.py --data RUN/data/cube --out RUN/switch/still_demos_cube.json
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np

CLOSE_DROP_RAD = 0.02  # the opening this far below its largest value: the close has begun
LIFT_M = 0.005  # the object this far above its start: it was lifted
STALL_STEPS, STALL_M = 500, 0.001  # the tip moved less than STALL_M over the last STALL_STEPS: stalled


def classify(states: np.ndarray) -> tuple[str, bool]:
    """(kind, stalled) of one failed episode's states (T, 11)."""
    from lerobot_chopsticks.layout import OBJECT, OPENING, POS

    opening, rise = states[:, OPENING], states[:, OBJECT][:, 2] - states[0, OBJECT][2]
    tip = states[-STALL_STEPS:, POS]
    stalled = bool(np.linalg.norm(tip.max(0) - tip.min(0)) < STALL_M)
    if not (opening < opening.max() - CLOSE_DROP_RAD).any():
        return "no close", stalled
    return ("dropped" if rise.max() >= LIFT_M else "missed"), stalled


def still_demonstrations(data: Path, frame: str = "robot", windows=(25, 50, 100)) -> dict:
    """Per window length, how many demonstrations hold still over one (the ``stall`` switch's test),
    their tip in the robot frame or, with ``frame="object"``, relative to the object."""
    import torch
    from common.demos import load_demos
    from numpy.lib.stride_tricks import sliding_window_view

    from lerobot_chopsticks.frames import state_to_object_frame
    from lerobot_chopsticks.policies.bc_knn_ensemble.configuration_bc_knn_ensemble import BCKnnEnsembleConfig
    from lerobot_chopsticks.policies.bc_knn_ensemble.modeling_bc_knn_ensemble import held_still, stall_pose

    config, demos = BCKnnEnsembleConfig(device="cpu"), load_demos(data)
    states = demos.states
    if frame == "object":
        states = state_to_object_frame(torch.from_numpy(states)).numpy()
    counts = dict.fromkeys(windows, 0)
    for episode in np.unique(demos.episode):
        poses = stall_pose(states[demos.episode == episode])
        for steps in windows:
            still = held_still(
                sliding_window_view(poses, steps, axis=0), config.stall_m, config.stall_rad, axis=-1
            )
            counts[steps] += bool(still.any())
    return {
        "data": str(data),
        "frame": frame,
        "episodes": len(np.unique(demos.episode)),
        "still_over_steps": counts,
    }


def failures(obj: str, checkpoint: Path, episodes: int, episode_length: int) -> dict:
    from lerobot.utils.constants import OBS_STATE

    from lerobot_chopsticks.envs import ChopsticksEnvConfig
    from lerobot_chopsticks.layout import STATE_DIM
    from lerobot_chopsticks.reproduce.evaluate import GRID_TRIALS, run_eval_policy
    from lerobot_chopsticks.seeds import VALIDATION_START_SEED

    env_cfg = ChopsticksEnvConfig(task=obj, placement="random", episode_length=episode_length)
    info = run_eval_policy(env_cfg, checkpoint, episodes, VALIDATION_START_SEED, min(episodes, GRID_TRIALS))
    states = info["episodes"][OBS_STATE].numpy().reshape(-1, STATE_DIM)
    index = info["episodes"]["episode_index"].numpy()
    per_failure = {}
    for episode in info["per_episode"]:
        if not episode["success"]:  # its last frame is the observation after the end: the next reset's
            kind, stalled = classify(states[index == episode["episode_ix"]][:-1])
            per_failure[int(episode["seed"])] = {"kind": kind, "stalled": stalled}
    return {
        "object": obj,
        "checkpoint": str(checkpoint),
        "successes": [bool(ep["success"]) for ep in info["per_episode"]],
        "env_seeds": [int(ep["seed"]) for ep in info["per_episode"]],
        "failures": per_failure,
        "kinds": dict(Counter(f["kind"] for f in per_failure.values())),
        "stalled": sum(f["stalled"] for f in per_failure.values()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--object")
    parser.add_argument("--checkpoint", type=Path)
    parser.add_argument("--data", type=Path, help="count the still demonstrations of this dataset instead")
    parser.add_argument(
        "--frame", choices=["robot", "object"], default="robot", help="with --data: the tip's frame"
    )
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--episode-length", type=int, default=1500)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.data is not None:
        record = summary = still_demonstrations(args.data, args.frame)
    elif args.object and args.checkpoint:
        record = failures(args.object, args.checkpoint, args.episodes, args.episode_length)
        summary = {k: record[k] for k in ("kinds", "stalled")}
        summary["success"] = f"{sum(record['successes'])}/{args.episodes}"
    else:
        parser.error("give --object and --checkpoint, or --data")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
