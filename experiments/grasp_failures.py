"""How BC agents fail the grasp (issue #11): each validation failure classified, and the sticks'
pose at the start of the close compared with the demonstrations'.

    .venv/bin/python experiments/grasp_failures.py --task cube --data outputs/x/data/cube \
        --seed 1001 --out outputs/x/grasp_failures_cube.json

Trains the chosen configuration in process (``common/bc_trainer.py``'s ``train``: residual pose, the paper's noise,
the opening's own eta 0.5, lerobot-train's clipping and sampling order), rolls it out on the
validation placements with the ``settle`` labeller in shadow (which names the phase), and reports
per failure the phases reached and how far the object rose; then, at the close onset (the first
step at which the opening is 20 mrad below the expert's open angle), the object in the sticks'
frame and how far the tip moves in the next 10 steps, for the demonstrations and for the agent's
successes and failures. Last, whether the labeller can recover: the agent is rolled out again and
handed over to a fresh ``settle`` labeller ``--handover-after`` steps after the labeller's phase
first became "lift", and the labeller's success from there is counted.
"""

from __future__ import annotations

import argparse
import json
from argparse import Namespace
from pathlib import Path

import mujoco
import numpy as np
import torch
from common.bc_trainer import Learner, load_net, settings_from, train
from common.demos import load_demos
from common.labellers import make_labeller
from common.rollouts import Episode, evaluate, summarise

from lerobot_chopsticks.layout import OBJECT, OPENING, POS, QUAT
from lerobot_chopsticks.seeds import VALIDATION_START_SEED

FEATURES = ("object_dip_mm", "rel_x_mm", "rel_y_mm", "rel_z_mm", "tip_dz_next_10_mm")


def object_in_sticks_frame(state: np.ndarray) -> np.ndarray:
    conj, out = np.empty(4), np.empty(3)
    mujoco.mju_negQuat(conj, state[QUAT] / np.linalg.norm(state[QUAT]))
    mujoco.mju_rotVecQuat(out, state[OBJECT] - state[POS], conj)
    return out


def close_onset_features(states: np.ndarray, opened: float) -> list[float] | None:
    """The FEATURES at the close onset of one episode, or None if the sticks never closed."""
    closed = states[:, OPENING] < opened - 0.02
    if not closed.any():
        return None
    i = int(np.argmax(closed))
    later = min(i + 10, len(states) - 1)
    rest_z = states[0, OBJECT][2]
    return [
        1e3 * (states[: i + 1, OBJECT][:, 2].min() - rest_z),
        *(1e3 * object_in_sticks_frame(states[i])).tolist(),
        1e3 * (states[later, 2] - states[i, 2]),
    ]


def summarise_features(rows: list[list[float]]) -> dict:
    """Median and 10-90 % range of each feature; just the count for a group with no rows (a tiny run)."""
    if not rows:
        return {"n": 0}
    v = np.array(rows)
    return {
        "n": len(rows),
        **{
            name: {
                "median": float(np.median(v[:, j])),
                "p10": float(np.percentile(v[:, j], 10)),
                "p90": float(np.percentile(v[:, j], 90)),
            }
            for j, name in enumerate(FEATURES)
        },
    }


def failure(episode: Episode) -> dict:
    rise = episode.states[:, OBJECT][:, 2] - episode.states[0, OBJECT][2]
    phases = episode.phases
    return {
        "seed": episode.seed,
        "first_step": {p: (phases.index(p) if p in phases else None) for p in ("descend", "close", "lift")},
        "lift_steps": phases.count("lift"),
        "max_rise_mm": round(1e3 * float(rise.max()), 1),
        "final_opening": round(float(episode.states[-1, OPENING]), 3),
    }


def handover(policy, task: str, seed: int, after: int) -> tuple[bool, bool]:
    """(handed over, success): the agent drives until the labeller in shadow has said "lift"
    ``after`` times, then the labeller drives."""
    from lerobot_chopsticks.sim.env import ChopsticksEnv

    env = ChopsticksEnv(task, placement="random")
    labeller = make_labeller(task, "settle")
    obs, _ = env.reset(seed=seed)
    lifts, done, info = 0, False, {}
    while not done:
        state = obs["agent_pos"]
        label = labeller.act(state)
        lifts += labeller.phase == "lift"
        obs, _, terminated, truncated, info = env.step(label if lifts >= after else policy(state)[0])
        done = terminated or truncated
    env.close()
    return lifts >= after, bool(info["is_success"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="cube")
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--seed", type=int, default=1001)
    p.add_argument("--episodes", type=int, default=25)
    p.add_argument("--demo-episodes", type=int, default=200, help="demonstrations to compare with")
    p.add_argument("--handover-after", type=int, default=20, help="labeller's lift steps before it drives")
    p.add_argument("--load", type=Path, default=None, help="a saved network (state_dict) instead of training")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    torch.set_num_threads(1)
    demos = load_demos(args.data)
    settings = settings_from(
        Namespace(
            residual=True,
            eta=0.1,
            opening_eta=0.5,
            hidden="",
            noise_dims="",
            noise_fraction=0.2,
            opening_weight=None,
        )
    )
    if args.load is None:
        net = train(
            demos.states,
            demos.actions,
            settings,
            "object",
            10_000,
            seed=args.seed,
            grad_clip=10,
            epoch_sampling=True,
        )
    else:  # e.g. a DAgger round's network (bc_study.py dagger --save)
        net = load_net(args.load, settings)
    learner = Learner(net, "object")
    episodes = evaluate(learner, args.task, args.episodes, labeller="settle")
    opened = make_labeller(args.task, "settle")._opened
    demo_rows = [
        close_onset_features(demos.states[demos.episode == e], opened)
        for e in np.unique(demos.episode)[: args.demo_episodes]
    ]
    groups = {"demonstrations": demo_rows, "agent_successes": [], "agent_failures_that_closed": []}
    for e in episodes:
        row = close_onset_features(e.states, opened)
        if row is not None:
            groups["agent_successes" if e.success else "agent_failures_that_closed"].append(row)
    result = {
        "args": {k: str(v) for k, v in vars(args).items()},
        "validation": summarise(episodes),
        "failures": [failure(e) for e in episodes if not e.success],
        "at_close_onset": {k: summarise_features([r for r in v if r is not None]) for k, v in groups.items()},
    }
    handed = [
        handover(learner, args.task, VALIDATION_START_SEED + i, args.handover_after)
        for i in range(args.episodes)
    ]
    result["handover_to_labeller"] = {
        "after_lift_steps": args.handover_after,
        "handed_over": sum(h for h, _ in handed),
        "labeller_succeeds": sum(ok for h, ok in handed if h),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1, default=float))
    print(json.dumps({k: result[k] for k in ("validation", "handover_to_labeller")}, default=float))


if __name__ == "__main__":
    main()
