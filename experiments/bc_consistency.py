"""Train/eval consistency of a trained agent (issue #11): does ``lerobot-eval``'s path reproduce the
recorded demonstrations' actions?

    .venv/bin/python experiments/bc_consistency.py --policy outputs/x/train/bc_objc/cube/checkpoints/last/pretrained_model \
        --data outputs/x/data/cube --task cube

The states of the dataset's last ``--episodes`` episodes go through exactly what ``lerobot-eval``
uses (``make_policy`` + ``make_pre_post_processors`` from the checkpoint, via
``reproduce.evaluate.load_policy``), one state at a time as the env hands them over; the commands
are compared with the recorded actions per phase of the mean-style expert (approach / descend /
close / lift). The same states through the bare network (frame transform by hand) must give the
same commands: a difference is a bug in the processors, not in the learning.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from common.bc_trainer import Learner
from common.demos import Demos, load_demos
from common.labellers import shadow_expert
from common.rollouts import open_loop_errors, report


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", type=Path, required=True, help="a pretrained_model folder")
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--task", default="cube")
    p.add_argument("--episodes", type=int, default=20, help="the dataset's last N episodes")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    from lerobot.utils.constants import OBS_STATE

    from lerobot_chopsticks.envs import ChopsticksEnvConfig
    from lerobot_chopsticks.reproduce.evaluate import load_policy

    torch.set_num_threads(1)
    demos = load_demos(args.data)
    last = demos.episode >= demos.episode.max() + 1 - args.episodes
    demos = Demos(demos.states[last], demos.actions[last], demos.episode[last])
    cfg, policy, pre, post = load_policy(ChopsticksEnvConfig(task=args.task), args.policy)

    def through_eval_path(states: np.ndarray) -> np.ndarray:
        out = []
        for state in states:
            with torch.no_grad():
                batch = pre({OBS_STATE: torch.as_tensor(state, dtype=torch.float32)[None]})
                out.append(post(policy.select_action(batch)).numpy()[0])
        return np.array(out, dtype=np.float64)

    phases = shadow_expert(demos, args.task)[1]
    eval_path = through_eval_path(demos.states)
    bare = Learner(policy.network, cfg.frame)(demos.states)
    result = {
        "policy": str(args.policy),
        "frames": len(demos.states),
        "max_abs_difference_eval_path_vs_bare_network": float(np.abs(eval_path - bare).max()),
        "errors_per_phase": open_loop_errors(
            lambda s: through_eval_path(s), demos.states, demos.actions, phases
        ),
    }
    report(result, args.out)


if __name__ == "__main__":
    main()
