"""How a saved BC network fits the squeeze and the lift onset on the cube (issue #11).

    .venv/bin/python experiments/close_fit.py --data outputs/x/data/cube --load outputs/x/st/net_cube_1001.pt
    .venv/bin/python experiments/close_fit.py --data outputs/x/data/cube --load outputs/x/st/priv/priv_s1000.pt \
        --privileged --rollouts 25

Networks come from ``bc_study.py rollouts --residual ... --save`` (a ``BCNetwork``) or ``bc_study.py
privileged --residual ... --save`` (a ``PhaseBC``, given the expert's phase). Along the first
``--demos`` demonstrations, with the phase of the episode's own (styled) expert: per step of the
close, the label's position relative to the tip and the network's error (mm, medians, robot
frame), and the same at the first lift step. ``--rollouts N`` (privileged only) rolls the network
out on the validation placements, the phase from a mean-style expert in shadow, and prints per
episode the phases' lengths and the close-onset features of ``grasp_failures.py``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import grasp_failures
import numpy as np
import torch
from common.bc_trainer import PhaseBC
from common.demos import PHASES, Demos, demo_phases, from_frame, load_demos, to_frame
from common.labellers import make_labeller
from common.rollouts import privileged_rollout, report

from lerobot_chopsticks.layout import POS
from lerobot_chopsticks.policies.common.bc import BCNetwork
from lerobot_chopsticks.seeds import VALIDATION_START_SEED

CLOSE = PHASES.index("close")
LIFT = PHASES.index("lift")


def close_steps(phases: np.ndarray, episode: np.ndarray) -> np.ndarray:
    """1, 2, ... along each run of close frames of an episode; 0 elsewhere."""
    steps = np.zeros(len(phases), int)
    for i, phase in enumerate(phases):
        if phase == CLOSE:
            same_run = i > 0 and phases[i - 1] == CLOSE and episode[i] == episode[i - 1]
            steps[i] = steps[i - 1] + 1 if same_run else 1
    return steps


def fit_along_demos(net, privileged: bool, demos: Demos, phases: np.ndarray) -> dict:
    with torch.no_grad():
        states, _ = to_frame(demos.states, None, "object")
        out = net(states, torch.as_tensor(phases)) if privileged else net(states)
        pred = from_frame(out, demos.states, "object").numpy()
    error = 1e3 * (pred[:, POS] - demos.actions[:, POS])
    label = 1e3 * (demos.actions[:, POS] - demos.states[:, POS])

    def medians(mask: np.ndarray) -> dict:
        return {
            "frames": int(mask.sum()),
            "label_minus_tip_mm": np.median(label[mask], 0).round(2).tolist(),
            "error_mm": np.median(error[mask], 0).round(2).tolist(),
        }

    steps = close_steps(phases, demos.episode)
    first_lift = np.r_[False, (phases[1:] == LIFT) & (phases[:-1] == CLOSE)]
    return {
        "close_step": {
            int(k): medians(steps == k) for k in range(1, steps.max() + 1) if (steps == k).sum() >= 20
        },
        "first_lift_step": medians(first_lift),
        "error_norm_mm_by_phase": {
            name: float(np.median(np.linalg.norm(error[phases == i], axis=1)))
            for i, name in enumerate(PHASES)
        },
    }


def privileged_rollouts(net, episodes: int) -> list[dict]:
    from lerobot_chopsticks.sim.env import ChopsticksEnv

    env = ChopsticksEnv("cube", placement="random")
    opened = make_labeller("cube")._opened
    rows = []
    for seed in range(VALIDATION_START_SEED, VALIDATION_START_SEED + episodes):
        episode = privileged_rollout(env, net, "object", "cube", seed)
        features = grasp_failures.close_onset_features(episode.states, opened)
        rows.append(
            {
                "seed": seed,
                "success": episode.success,
                "phase_steps": {p: episode.phases.count(p) for p in PHASES},
                "close_onset": None
                if features is None
                else dict(zip(grasp_failures.FEATURES, features, strict=True)),
            }
        )
    env.close()
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, required=True, help="the cube dataset the network was trained on")
    p.add_argument("--load", type=Path, required=True, help="a saved network (state_dict)")
    p.add_argument("--privileged", action="store_true", help="the network is a PhaseBC")
    p.add_argument("--hidden", default="64x32")
    p.add_argument("--demos", type=int, default=100)
    p.add_argument("--rollouts", type=int, default=0, help="privileged: validation rollouts")
    p.add_argument("--out", type=Path, default=None, help="JSON output")
    args = p.parse_args()
    torch.set_num_threads(1)
    hidden = [int(h) for h in args.hidden.split("x")]
    net = (PhaseBC if args.privileged else BCNetwork)(hidden, residual_pose=True)
    net.load_state_dict(torch.load(args.load))
    net.eval()
    demos = load_demos(args.data, args.demos)
    result = {
        "args": {k: str(v) for k, v in vars(args).items()},
        "along_demos": fit_along_demos(net, args.privileged, demos, demo_phases(args.data, demos, "cube")),
    }
    if args.rollouts:
        if not args.privileged:
            p.error("--rollouts is for a privileged network (bc_study.py rollouts evaluates the others)")
        result["rollouts"] = privileged_rollouts(net, args.rollouts)
    report(result, args.out)


if __name__ == "__main__":
    main()
