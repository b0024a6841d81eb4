"""Decisive experiments on why BC fails (issue #11): in-process BC training, rollouts, DAgger.

    .venv/bin/python experiments/bc_study.py open-loop --data outputs/x/data/cube
    .venv/bin/python experiments/bc_study.py rollouts --data outputs/x/data/cube [--eta 0.1]
    .venv/bin/python experiments/bc_study.py dagger --data outputs/x/data/cube --rounds 4
    .venv/bin/python experiments/bc_study.py shadow-labels --data outputs/x/data/cube --episodes 100

``shadow-labels``: DAgger's labeller on the first ``--episodes`` demonstrations' own states,
against their recorded actions.

The trainer is ``common/bc_trainer.py``'s bare in-memory loop over the project's own BC network and
loss (``policies/common/bc.py``), the frame transform of ``frames.py`` and the env of ``sim/env.py``;
it is for sweeps only (every agent of the final table is trained by ``lerobot-chopsticks train``). Evaluation is on validation placements: uniform random, seeds
``VALIDATION_START_SEED`` + i (never the Table I grid). DAgger's own rollouts use seeds from
``DAGGER_START_SEED``; its labeller is ``common/labellers.py``'s ``make_labeller`` (``--labeller``): by default the
mean-style scripted expert run in shadow along the learner's trajectory (its phase counters follow
the learner's states), or versions of it without that history. ``labeller-drives`` lets a labeller
drive the robot itself on the validation placements.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from common.bc_trainer import Learner, as_policy, load_net, settings_from, train
from common.demos import PHASES, Demos, demo_phases, keyframe_weights, load_demos
from common.labellers import LABELLERS, shadow_expert, shadow_label_gaps
from common.noisy_demos import noisy_demos
from common.rollouts import (
    TAKEOVER_POINTS,
    evaluate,
    open_loop_errors,
    privileged_rollout,
    report,
    rollout,
    summarise,
    summarise_bools,
    takeover,
)

from lerobot_chopsticks.policies.common.bc import BCNetwork
from lerobot_chopsticks.seeds import DAGGER_START_SEED, VALIDATION_START_SEED


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "mode",
        choices=[
            "open-loop",
            "rollouts",
            "dagger",
            "noisy-demos",
            "takeover",
            "privileged",
            "shadow-labels",
            "labeller-drives",
        ],
    )
    p.add_argument("--data", type=Path, required=True, help="a collected dataset root (one object)")
    p.add_argument("--task", default="cube")
    p.add_argument("--demos", type=int, default=None, help="first N demonstrations (default all)")
    p.add_argument("--frame", default="object", choices=["robot", "object", "sticks"])
    p.add_argument("--eta", type=float, default=0.0)
    p.add_argument("--hidden", default="", help="e.g. 64x32")
    p.add_argument("--noise-dims", default="", help="comma-separated state names (default all)")
    p.add_argument("--noise-fraction", type=float, default=0.2)
    p.add_argument("--opening-weight", type=float, default=None)
    p.add_argument("--steps", type=int, default=10_000)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--episodes", type=int, default=25, help="validation rollouts")
    p.add_argument(
        "--object-y",
        type=float,
        nargs=2,
        default=None,
        metavar=("LOW", "HIGH"),
        help="rollouts, labeller-drives: only validation seeds whose object's y (m) is in this band",
    )
    p.add_argument(
        "--members", type=int, default=1, help="rollouts: average N networks (seeds SEED..SEED+N-1)"
    )
    p.add_argument("--rounds", type=int, default=4, help="DAgger rounds")
    p.add_argument("--round-episodes", type=int, default=50, help="DAgger rollouts per round")
    p.add_argument("--aggregate-steps", type=int, default=None, help="dagger: first N steps per rollout")
    p.add_argument(
        "--demo-share", type=float, default=None, help="dagger: share of each batch from the demonstrations"
    )
    p.add_argument(
        "--history",
        default="",
        help="rollouts: lags in steps, e.g. 5,15: the network also sees the state's change over each (HistoryBC)",
    )
    p.add_argument(
        "--history-noise", action="store_true", help="rollouts --history: noise each past state too"
    )
    p.add_argument("--no-model-error", action="store_true")
    p.add_argument("--residual", action="store_true", help="BCSettings.residual_pose")
    p.add_argument("--opening-eta", type=float, default=None, help="BCSettings.opening_noise_eta")
    p.add_argument("--cosine", action="store_true", help="cosine-annealed learning rate to 0")
    p.add_argument(
        "--ema", type=float, default=None, help="exponential moving average of the weights (decay)"
    )
    p.add_argument("--grad-clip", type=float, help="clip the gradient norm (lerobot-train: 10)")
    p.add_argument(
        "--relabel-demos", action="store_true", help="dagger: train on the labeller's labels of the demos"
    )
    p.add_argument(
        "--epoch-sampling", action="store_true", help="lerobot-train's order: a permutation per epoch"
    )
    p.add_argument(
        "--labeller",
        choices=LABELLERS,
        default="shadow",
        help="DAgger's labeller (make_labeller)",
    )
    p.add_argument("--keyframe-weight", type=float, default=1.0, help="rollouts: keyframe_weights")
    p.add_argument("--keyframe-window", type=int, default=10, help="rollouts: steps either side")
    p.add_argument("--noise-scale", choices=["std", "var", "unit"], default="std", help="sigma_hat")
    p.add_argument("--save", type=Path, default=None, help="save the (last) network's state_dict here")
    p.add_argument(
        "--load",
        type=Path,
        nargs="+",
        default=None,
        help="takeover, rollouts: networks saved with --save (several: their mean)",
    )
    p.add_argument("--out", type=Path, default=None, help="JSON output")
    p.add_argument("--pos-noise", type=float, default=0.003, help="noisy-demos: m")
    p.add_argument("--open-noise", type=float, default=0.015, help="noisy-demos: rad")
    p.add_argument("--rho", type=float, default=0.95, help="noisy-demos: per-step correlation")
    p.add_argument("--npz", type=Path, default=None, help="noisy-demos: output file")
    p.add_argument("--face-aligned", action="store_true", help="noisy-demos: face_aligned_expert")
    p.add_argument("--style-scale", type=float, default=1.0, help="noisy-demos: scaled_style_expert")
    args = p.parse_args()
    torch.set_num_threads(1)
    env_kw = {"model_error": 0.0, "actuation_noise": 0.0} if args.no_model_error else {}
    settings = settings_from(args)
    if args.mode == "noisy-demos":
        n = args.demos or 500
        print(
            json.dumps(
                noisy_demos(
                    args.task,
                    n,
                    args.pos_noise,
                    args.open_noise,
                    args.rho,
                    args.npz,
                    args.face_aligned,
                    args.style_scale,
                )
            )
        )
        return
    history = tuple(int(lag) for lag in args.history.split(",")) if args.history else ()
    if history and (args.mode != "rollouts" or args.load or args.save):
        raise SystemExit("--history: mode rollouts only, without --load and --save")
    demos = load_demos(args.data, args.demos)
    n_eps = len(np.unique(demos.episode))
    t0 = time.time()
    result: dict = {"args": {k: str(v) for k, v in vars(args).items()}, "settings": asdict(settings)}

    def fit(
        states: np.ndarray,
        actions: np.ndarray,
        weights: np.ndarray | None = None,
        phases=None,
        seed: int = args.seed,
    ) -> BCNetwork:
        return train(
            states,
            actions,
            settings,
            args.frame,
            args.steps,
            seed=seed,
            weights=weights,
            noise_scale=args.noise_scale,
            cosine=args.cosine,
            ema=args.ema,
            grad_clip=args.grad_clip,
            epoch_sampling=args.epoch_sampling,
            phases=phases,
            history=history,
            episode=demos.episode,
            history_noise=args.history_noise,
        )

    if args.mode == "open-loop":
        held = demos.episode >= int(0.9 * n_eps)
        net = fit(demos.states[~held], demos.actions[~held])
        phases = shadow_expert(
            Demos(demos.states[held], demos.actions[held], demos.episode[held]), args.task
        )[1]
        result["held_out"] = open_loop_errors(
            Learner(net, args.frame), demos.states[held], demos.actions[held], phases
        )
        phases_train = shadow_expert(
            Demos(demos.states[~held], demos.actions[~held], demos.episode[~held]), args.task
        )[1]
        result["train"] = open_loop_errors(
            Learner(net, args.frame), demos.states[~held], demos.actions[~held], phases_train
        )
    elif args.mode == "privileged":
        from lerobot_chopsticks.sim.env import ChopsticksEnv

        phases = demo_phases(args.data, demos, args.task)
        result["demo_phase_fractions"] = {p: float(np.mean(phases == i)) for i, p in enumerate(PHASES)}
        net = fit(demos.states, demos.actions, phases=phases)
        if args.save:
            torch.save(net.state_dict(), args.save)
        env = ChopsticksEnv(args.task, placement="random", **env_kw)
        seeds = range(VALIDATION_START_SEED, VALIDATION_START_SEED + args.episodes)
        result["validation"] = summarise_bools(
            [privileged_rollout(env, net, args.frame, args.task, s).success for s in seeds]
        )
    elif args.mode == "shadow-labels":
        result["shadow_label_gaps"] = shadow_label_gaps(demos, args.task, args.episodes, args.labeller)
    elif args.mode == "labeller-drives":
        result["validation"] = summarise(
            evaluate(None, args.task, args.episodes, labeller=args.labeller, object_y=args.object_y, **env_kw)
        )
    elif args.mode == "takeover":
        from lerobot_chopsticks.sim.env import ChopsticksEnv

        env = ChopsticksEnv(args.task, placement="random", **env_kw)
        learner = as_policy([load_net(path, settings) for path in args.load], args.frame)
        seeds = range(VALIDATION_START_SEED, VALIDATION_START_SEED + args.episodes)
        result["takeover"] = {
            when: summarise_bools([takeover(env, learner, args.task, s, when) for s in seeds])
            for when in TAKEOVER_POINTS
        }
        trace: list = []  # the first placement, handed over at the start of the descent
        takeover(env, learner, args.task, seeds[0], "descend", trace)
        result["trace_first_placement_from_descent"] = trace[:200]
    elif args.mode == "rollouts":
        weights = None
        if args.keyframe_weight != 1.0:
            weights = keyframe_weights(demos, args.keyframe_window, args.keyframe_weight)
            result["keyframe_fraction"] = float(np.mean(weights > 1))
        if args.load:
            nets = [load_net(path, settings) for path in args.load]
        else:
            nets = [
                fit(demos.states, demos.actions, weights, seed=args.seed + i) for i in range(args.members)
            ]
        if args.save:
            for i, net in enumerate(nets):
                path = args.save if len(nets) == 1 else args.save.with_name(f"{args.save.stem}_{i}.pt")
                torch.save(net.state_dict(), path)
        policy = as_policy(nets, args.frame)
        result["validation"] = summarise(
            evaluate(policy, args.task, args.episodes, object_y=args.object_y, **env_kw)
        )
    else:
        from lerobot_chopsticks.sim.env import ChopsticksEnv

        states, labels = demos.states, demos.actions
        if args.relabel_demos:  # the demonstrations' own actions replaced by the labeller's
            labels = shadow_expert(demos, args.task, args.labeller)[0]
        env = ChopsticksEnv(args.task, placement="random", **env_kw)
        rounds = []
        seed = DAGGER_START_SEED
        n_demos = len(states)
        for r in range(args.rounds + 1):
            weights = None
            if args.demo_share is not None and len(states) > n_demos:
                # Each batch draws this share from the demonstrations, the rest from the rollouts.
                weights = np.where(
                    np.arange(len(states)) < n_demos,
                    args.demo_share / n_demos,
                    (1 - args.demo_share) / (len(states) - n_demos),
                )
            net = fit(states, labels, weights)
            if args.save:
                torch.save(net.state_dict(), args.save.with_name(f"{args.save.stem}_round{r}.pt"))
            learner = Learner(net, args.frame)
            val = summarise(evaluate(learner, args.task, args.episodes, **env_kw))
            rounds.append(
                {"round": r, "labels": len(states), "validation": val, "elapsed_s": round(time.time() - t0)}
            )
            print(json.dumps(rounds[-1]), flush=True)
            if r == args.rounds:
                break
            new = [
                rollout(env, learner, args.task, seed + i, labeller=args.labeller)
                for i in range(args.round_episodes)
            ]
            seed += args.round_episodes
            rounds[-1]["rollout_success"] = summarise(new)["success"]
            keep = slice(args.aggregate_steps)  # None: whole episodes, failed tails too
            states = np.concatenate([states] + [e.states[keep] for e in new])
            labels = np.concatenate([labels] + [e.labels[keep] for e in new])
            if args.save:
                np.savez(args.save.with_name(f"{args.save.stem}_data.npz"), states=states, actions=labels)
        result["rounds"] = rounds
    result["elapsed_s"] = round(time.time() - t0)
    report(result, args.out)


if __name__ == "__main__":
    main()
