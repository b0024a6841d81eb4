"""Latency of the policies' select_action and their lerobot-train throughput (issues #5, #13).

1. select_action with pre- and post-processing, batch 1, on CPU (torch.set_num_threads(1)), over
   synthetic pick demonstrations (tests/policy_helpers.py) of ``--frames`` frames (default 900k,
   the paper's 3 x 500 x 600): p50, p90 and p99 of ``--queries`` steps of held-out episodes,
   replayed after reset() every 600 steps, for noise_bc, knn and bc_knn_ensemble (object frame),
   each beside a bare torch forward of the same MLP (the floor); then LeRobot's ACT and Diffusion
   Policy built from configs/act.json and configs/diffusion.json (``--chunk-policies``), through
   the processors lerobot-eval builds for them (normalisation stats from the same demonstrations)
   and given the env's two inputs (the 11-D state and the object position). They predict chunks:
   most calls pop a queued action, one in ``n_action_steps`` (or after reset()) runs the model.
   Figures: every call, the refill calls (those that ran ``predict_action_chunk``) and the popping
   calls apart, and the processors alone (pre + post with no policy, the floor of a popping call).
   Weights are untrained: latency does not depend on them.
2. lerobot-train steps/s on a synthetic dataset (20 episodes x 300 frames, with
   ``observation.environment_state``): configs/bc_objc_noise.json at batch 256 in the steady state
   (LeRobot's own update_s + data_s of its last log window) and from the wall-clock difference of
   two runs (``--train-steps`` and ``--train-steps-short``, which cancels start-up but not the
   variable start-up of data-loader workers), against a bare in-memory loop of the same model,
   loss and noise (Adam, random batches of 256 from a tensor); then one run of
   ``--chunk-train-steps`` steps of configs/act.json and configs/diffusion.json at their own batch
   sizes, logging every step: the median of LeRobot's per-step update_s + data_s, the first step
   left out (warm-up), beside noise_bc's.
3. From 1 and 2, the time of a paper-scale row of ACT / Diffusion Policy: training the config's
   ``steps`` on each object, plus ``reproduce``'s full-scale evaluation (trials x objects x at most
   episode_length steps, every step one select_action at the measured mean cost per call; the
   simulator's own env.step, ~0.2 ms, docs/PERFORMANCE.md, is left out).

    .venv/bin/python benchmarks/bench_policies.py [--frames 900000] [--train-steps 600] [--num-workers 0]
        [--chunk-policies act diffusion] [--chunk-train-steps 6] [--skip-train] [--out bench_policies.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import datasets
import numpy as np
import torch
from torch import Tensor

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from lerobot.configs import FeatureType, PolicyFeature  # noqa: E402
from lerobot.configs.policies import PreTrainedConfig  # noqa: E402
from lerobot.policies.factory import get_policy_class, make_pre_post_processors  # noqa: E402
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE  # noqa: E402
from policy_helpers import make_dataset, synthetic_episodes  # noqa: E402

from lerobot_chopsticks.frames import action_to_object_frame, state_to_object_frame  # noqa: E402
from lerobot_chopsticks.layout import OBJECT  # noqa: E402
from lerobot_chopsticks.policies.bc_knn_ensemble.configuration_bc_knn_ensemble import (  # noqa: E402
    BCKnnEnsembleConfig,
)
from lerobot_chopsticks.policies.bc_knn_ensemble.modeling_bc_knn_ensemble import (  # noqa: E402
    BCKnnEnsemblePolicy,
)
from lerobot_chopsticks.policies.common.bc import bc_loss  # noqa: E402
from lerobot_chopsticks.policies.knn.configuration_knn import KnnConfig  # noqa: E402
from lerobot_chopsticks.policies.knn.modeling_knn import KnnPolicy  # noqa: E402
from lerobot_chopsticks.policies.noise_bc.configuration_noise_bc import NoiseBCConfig  # noqa: E402
from lerobot_chopsticks.policies.noise_bc.modeling_noise_bc import NoiseBCPolicy  # noqa: E402
from lerobot_chopsticks.reproduce.evaluate import KnnTrace  # noqa: E402
from lerobot_chopsticks.reproduce.pipeline import CONFIGS_DIR, SCALES  # noqa: E402
from lerobot_chopsticks.reproduce.report import OBJECTS  # noqa: E402
from lerobot_chopsticks.training.minibatch import fit, uniform_rows  # noqa: E402

EPISODE_LENGTH = 600
CONFIGS = CONFIGS_DIR  # lerobot_chopsticks/configs/ (configs/ at the root links there)
FEATURES = {
    "input_features": {OBS_STATE: PolicyFeature(FeatureType.STATE, (11,))},
    "output_features": {ACTION: PolicyFeature(FeatureType.ACTION, (8,))},
}
# What lerobot-eval --env.type=chopsticks gives ACT and Diffusion Policy (envs/configuration_chopsticks.py).
CHUNK_FEATURES = {
    "input_features": {
        OBS_STATE: PolicyFeature(FeatureType.STATE, (11,)),
        OBS_ENV_STATE: PolicyFeature(FeatureType.ENV, (3,)),
    },
    "output_features": {ACTION: PolicyFeature(FeatureType.ACTION, (8,))},
}


def demonstrations(n_frames: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    episodes = synthetic_episodes(math.ceil(n_frames / EPISODE_LENGTH), EPISODE_LENGTH, seed)
    states = torch.from_numpy(np.concatenate([s for s, _ in episodes])[:n_frames]).float()
    actions = torch.from_numpy(np.concatenate([a for _, a in episodes])[:n_frames]).float()
    return states, actions


def percentiles_ms(times_ns: list[int]) -> dict:
    """n, mean, p50, p90 and p99 in ms."""
    times = np.asarray(times_ns) / 1e6
    if len(times) == 0:
        return {"n": 0}
    p50, p90, p99 = np.percentile(times, [50, 90, 99])
    return {
        "n": len(times),
        "mean": float(times.mean()),
        "p50": float(p50),
        "p90": float(p90),
        "p99": float(p99),
    }


def observation(policy, state: Tensor) -> dict[str, Tensor]:
    """The policy's inputs for one 11-D state, as lerobot-eval's observation mapping gives them."""
    found = {OBS_STATE: state}
    if OBS_ENV_STATE in policy.config.input_features:
        found[OBS_ENV_STATE] = state[OBJECT]
    return found


def time_select_action(policy, queries: Tensor, stats: dict | None = None, chunks: bool = False) -> dict:
    """Times (ms) of pre-processor + select_action + post-processor, one state at a time: every call
    (``all``, the first 10 left out as warm-up), and apart the calls that ran the policy's
    ``predict_action_chunk`` (``refill``) and those that popped a queued action (``pop``), for
    policies that predict chunks (``chunks``)."""
    pre, post = make_pre_post_processors(policy.config, dataset_stats=stats)
    policy.eval()
    refills = []
    if chunks:
        predict = policy.predict_action_chunk

        def counted(*args, **kwargs):
            refills.append(True)
            return predict(*args, **kwargs)

        policy.predict_action_chunk = counted
    times, refilled = [], []
    with torch.inference_mode():
        for step, state in enumerate(queries):
            if step % EPISODE_LENGTH == 0:
                policy.reset()
            inputs = observation(policy, state)
            before = len(refills)
            start = time.perf_counter_ns()
            post(policy.select_action(pre(inputs)))
            times.append(time.perf_counter_ns() - start)
            refilled.append(len(refills) > before)
    if chunks:
        del policy.predict_action_chunk
    times, refilled = times[10:], refilled[10:]
    found = {"all": percentiles_ms(times)}
    if any(refilled):
        found["refill"] = percentiles_ms([t for t, r in zip(times, refilled, strict=True) if r])
        found["pop"] = percentiles_ms([t for t, r in zip(times, refilled, strict=True) if not r])
    return found


def time_processors(policy, queries: Tensor, stats: dict | None = None) -> dict:
    """pre-processor + post-processor of a fixed action, no policy: the floor of a popping call."""
    pre, post = make_pre_post_processors(policy.config, dataset_stats=stats)
    action = torch.zeros(1, policy.config.output_features[ACTION].shape[0])
    times = []
    with torch.inference_mode():
        for state in queries:
            inputs = observation(policy, state)
            start = time.perf_counter_ns()
            pre(inputs)
            post(action)
            times.append(time.perf_counter_ns() - start)
    return percentiles_ms(times[10:])


def time_bare_forward(mlp: torch.nn.Module, queries: Tensor) -> dict:
    times = []
    with torch.inference_mode():
        for state in queries:
            start = time.perf_counter_ns()
            mlp(state[None])
            times.append(time.perf_counter_ns() - start)
    return percentiles_ms(times[10:])


def config_policy_section(name: str) -> dict:
    return json.loads((CONFIGS / f"{name}.json").read_text())["policy"]


def chunk_policy(name: str):
    """LeRobot's policy built from configs/<name>.json's policy section, with the env's features."""
    fields = dict(config_policy_section(name))
    policy_type = fields.pop("type")
    for key, value in fields.items():
        if isinstance(value, list):
            fields[key] = tuple(value)
    config = PreTrainedConfig.get_choice_class(policy_type)(**fields, **CHUNK_FEATURES)
    return get_policy_class(policy_type)(config)


def dataset_stats(states: Tensor, actions: Tensor) -> dict:
    """Normalisation stats as LeRobot's dataset gives them, for the state, the object and the action."""

    def stats(x: Tensor) -> dict:
        return {"mean": x.mean(0), "std": x.std(0), "min": x.min(0).values, "max": x.max(0).values}

    return {OBS_STATE: stats(states), OBS_ENV_STATE: stats(states[:, OBJECT]), ACTION: stats(actions)}


def bench_select_action(n_frames: int, n_queries: int, chunk_policies: list[str]) -> dict:
    t0 = time.perf_counter()
    states, actions = demonstrations(n_frames, seed=0)
    episode_index = torch.arange(len(states)) // EPISODE_LENGTH
    object_states = state_to_object_frame(states)
    object_actions = action_to_object_frame(actions, states[:, OBJECT])
    queries = demonstrations(n_queries, seed=1)[0]
    print(f"synthetic demonstrations: {len(states)} frames ({time.perf_counter() - t0:.1f} s)")

    stats = {"mean": object_states.mean(0).numpy(), "std": object_states.std(0).numpy()}
    bc = NoiseBCPolicy(NoiseBCConfig(frame="object", device="cpu", **FEATURES))
    bc.network.set_state_stats(stats)

    knn = KnnPolicy(KnnConfig(frame="object", object_weight=1.0, device="cpu", **FEATURES))
    ensemble = BCKnnEnsemblePolicy(BCKnnEnsembleConfig(device="cpu", **FEATURES))
    ensemble.network.set_state_stats(stats)
    for policy in (knn, ensemble):
        policy.index.add(object_states, object_actions, torch.arange(len(states)), episode_index)
        t0 = time.perf_counter()
        policy.index.tree()
        print(
            f"{policy.name}: index of {len(policy.index)} frames, features + k-d tree {time.perf_counter() - t0:.1f} s"
        )
    t0 = time.perf_counter()
    ensemble.prepare()
    print(f"bc_knn_ensemble: alpha = {ensemble.alpha:.4g} calibrated in {time.perf_counter() - t0:.1f} s")

    floor = time_bare_forward(bc.network.mlp, queries)
    targets = {"noise_bc": 0.5, "knn": 1.0, "bc_knn_ensemble": 1.5}
    found = {"frames": len(states), "queries": n_queries, "torch_threads": torch.get_num_threads()}
    found["bare_mlp"] = floor
    print(
        f"\nselect_action, batch 1, pre + post included, {n_queries} steps, "
        f"{torch.get_num_threads()} torch thread(s) (ms)"
    )
    print(f"{'policy':18}{'p50':>8}{'p90':>8}{'p99':>8}{'target p50':>12}{'bare MLP p50':>14}")
    trace = KnnTrace(ensemble)
    for policy in (bc, knn, ensemble):
        times = time_select_action(policy, queries)["all"]
        found[policy.name] = {"all": times, "target_p50": targets[policy.name]}
        print(
            f"{policy.name:18}{times['p50']:8.3f}{times['p90']:8.3f}{times['p99']:8.3f}"
            f"{targets[policy.name]:12.1f}{floor['p50']:14.3f}"
        )
    trace.close_batch()
    reports = trace.episode_reports()
    if reports:
        share = np.mean([r["knn_fraction"] for r in reports])
        print(f"(the ensemble followed the k-NN on {100 * share:.0f}% of these steps)")
    if chunk_policies:
        found.update(bench_chunk_select_action(chunk_policies, states, actions, queries, found))
    return found


def bench_chunk_select_action(
    names: list[str], states: Tensor, actions: Tensor, queries: Tensor, paper: dict
) -> dict:
    """ACT / Diffusion Policy from the configs: every call, refills and pops, beside the processors
    alone and the paper's policies."""
    stats = dataset_stats(states, actions)
    found = {}
    print(
        f"\nLeRobot's chunking policies from configs/, batch 1, pre + post included, same steps "
        f"(ms; reset() every {EPISODE_LENGTH} steps)"
    )
    header = f"{'policy':18}{'calls':>7}{'p50':>9}{'p99':>9}{'mean':>9}"
    print(f"{header}   (pop: a queued action; refill: runs the model; processors: pre + post alone)")
    for name in names:
        t0 = time.perf_counter()
        policy = chunk_policy(name)
        times = time_select_action(policy, queries, stats, chunks=True)
        times["processors"] = time_processors(policy, queries, stats)
        times["parameters"] = sum(p.numel() for p in policy.parameters())
        times["n_action_steps"] = policy.config.n_action_steps
        found[name] = times
        label = f"{name} ({times['parameters'] / 1e6:.1f}M, {policy.config.n_action_steps}/chunk)"
        print(label)
        for part in ("all", "pop", "refill", "processors"):
            t = times.get(part, {"n": 0})
            if t["n"]:
                print(f"  {part:16}{t['n']:7d}{t['p50']:9.3f}{t['p99']:9.3f}{t['mean']:9.3f}")
        print(f"  ({time.perf_counter() - t0:.0f} s)")
    side = ", ".join(f"{n} {paper[n]['all']['p50']:.3f}" for n in ("noise_bc", "knn", "bc_knn_ensemble"))
    print(f"beside the paper's policies' select_action p50 (ms): {side}")
    return found


def lerobot_train(
    dataset,
    steps: int,
    num_workers: int | None,
    out: Path,
    config: str = "bc_objc_noise",
    batch_size: int | None = 256,
    log_freq: int | None = None,
    extra: tuple[str, ...] = (),
) -> tuple[float, str]:
    """Wall-clock seconds of one lerobot-train run of configs/<config>.json, and its log
    (``batch_size`` or ``num_workers`` None: the config's; ``extra``: more lerobot-train flags).
    A failed run raises ``subprocess.CalledProcessError`` with its output."""
    command = [
        str(Path(sys.executable).parent / "lerobot-train"),
        f"--config_path={CONFIGS / f'{config}.json'}",
        f"--dataset.repo_id={dataset.repo_id}",
        f"--dataset.root={dataset.root}",
        f"--steps={steps}",
        *([f"--batch_size={batch_size}"] if batch_size is not None else []),
        *([f"--num_workers={num_workers}"] if num_workers is not None else []),
        f"--log_freq={log_freq or min(steps, 200)}",
        f"--output_dir={out}",
        *extra,
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}  # 1 thread, like the bare loop
    start = time.perf_counter()
    result = subprocess.run(command, check=True, capture_output=True, text=True, env=env)
    return time.perf_counter() - start, result.stdout + result.stderr


def steady_steps_per_s(log: str) -> tuple[float, float, float]:
    """From LeRobot's last log window: steps/s, update_s and data_s (s per step; data includes the
    pre-processor), which leave out start-up and data-loader worker start-up."""
    update = float(re.findall(r"updt_s:([0-9.]+)", log)[-1])
    data = float(re.findall(r"data_s:([0-9.]+)", log)[-1])
    return 1.0 / (update + data), update, data


def bare_loop_steps_per_s(dataset, steps: int) -> float:
    data = dataset.hf_dataset.with_format("numpy")
    raw_states = torch.from_numpy(np.asarray(data[OBS_STATE], dtype=np.float32))
    states = state_to_object_frame(raw_states)
    actions = action_to_object_frame(
        torch.from_numpy(np.asarray(data[ACTION], dtype=np.float32)), raw_states[:, OBJECT]
    )
    policy = NoiseBCPolicy(NoiseBCConfig(frame="object", noise_eta=0.1, device="cpu", **FEATURES))
    policy.network.set_state_stats({"mean": states.mean(0).numpy(), "std": states.std(0).numpy()})
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    policy.train()

    def loss_of(rows: Tensor) -> Tensor:
        return bc_loss(policy.network, policy.config, policy.noise_scales, states[rows], actions[rows], True)[
            0
        ]

    start = time.perf_counter()
    fit(loss_of, optimizer, uniform_rows(len(states), 256, steps))
    return steps / (time.perf_counter() - start)


def per_step_steps_per_s(log: str) -> dict:
    """From a log written every step: the median steps/s of update_s + data_s, the first step
    (warm-up) left out when there are more."""
    update = [float(x) for x in re.findall(r"updt_s:([0-9.]+)", log)]
    data = [float(x) for x in re.findall(r"data_s:([0-9.]+)", log)]
    steps = [u + d for u, d in zip(update, data, strict=True)]
    kept = steps[1:] if len(steps) > 1 else steps
    return {
        "steps_logged": len(steps),
        "steps_kept": len(kept),
        "update_s": float(np.median(update[-len(kept) :])),
        "data_s": float(np.median(data[-len(kept) :])),
        "step_s": float(np.median(kept)),
        "steps_per_s": float(1.0 / np.median(kept)),
        "first_step_s": steps[0],
    }


def bench_training(
    train_steps: int, short_steps: int, num_workers: int | None, chunk_policies: list[str], chunk_steps: int
) -> dict:
    if num_workers is None:
        num_workers = json.loads((CONFIGS / "bc_objc_noise.json").read_text())["num_workers"]
    found = {"num_workers": num_workers}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        dataset = make_dataset(Path(tmp) / "ds", n_episodes=20, length=300, environment_state=True)
        print(f"\ntraining dataset: {dataset.num_frames} frames ({time.perf_counter() - t0:.0f} s)")
        short, _ = lerobot_train(dataset, short_steps, num_workers, Path(tmp) / "short")
        long, log = lerobot_train(dataset, train_steps, num_workers, Path(tmp) / "long")
        bare = bare_loop_steps_per_s(dataset, 2000)
        chunk_logs = {}
        for name in chunk_policies:
            wall, chunk_logs[name] = lerobot_train(
                dataset, chunk_steps, num_workers, Path(tmp) / name, config=name, batch_size=None, log_freq=1
            )
            found[name] = {"steps": chunk_steps, "wall_s": wall}
    wall = (train_steps - short_steps) / (long - short)
    steady, update, data = steady_steps_per_s(log)
    found["noise_bc"] = {
        "batch_size": 256,
        "steady_steps_per_s": steady,
        "update_s": update,
        "data_s": data,
        "wall_steps_per_s": wall,
        "runs_s": [short, long],
        "bare_loop_steps_per_s": bare,
    }
    print(f"lerobot-train noise_bc (configs/bc_objc_noise.json), batch 256, num_workers {num_workers}:")
    print(
        f"  steady state (LeRobot's last log window): {steady:.1f} steps/s = 1 / (update {update * 1e3:.1f} ms + data {data * 1e3:.1f} ms)"
    )
    print(
        f"  wall clock, runs of {train_steps} and {short_steps} steps ({long:.1f} s - {short:.1f} s): {wall:.1f} steps/s"
    )
    print(f"bare in-memory loop, same model, loss and noise: {bare:.1f} steps/s")
    print(f"ratio (target >= 0.5): {steady / bare:.3f} steady state, {wall / bare:.3f} wall clock")
    for name in chunk_policies:
        batch_size = json.loads((CONFIGS / f"{name}.json").read_text())["batch_size"]
        figures = per_step_steps_per_s(chunk_logs[name])
        found[name].update(figures, batch_size=batch_size)
        print(
            f"lerobot-train {name} (configs/{name}.json), batch {batch_size}, {chunk_steps} steps logged each: "
            f"{figures['steps_per_s']:.3f} steps/s = 1 / (update {figures['update_s']:.2f} s + data "
            f"{figures['data_s'] * 1e3:.1f} ms), median of {figures['steps_kept']}; first step "
            f"{figures['first_step_s']:.2f} s; run {found[name]['wall_s']:.0f} s in all "
            f"(beside noise_bc's {steady:.1f} steps/s at batch 256)"
        )
    return found


def paper_scale(select_action: dict, training: dict, names: list[str]) -> dict:
    """Hours of one paper-scale row per chunking policy: the config's training steps on each object
    and the full scale's grid trials at the measured mean select_action cost, every trial taken to
    the time limit (an upper bound: a success ends a trial early); env.step left out."""
    full = SCALES["full"]
    found = {}
    print(
        f"\npaper-scale row, {len(OBJECTS)} objects: training the config's steps per object + "
        f"{full.trials} trials x at most {full.episode_length} steps per object (1 torch thread, this load)"
    )
    for name in names:
        if name not in select_action or name not in training:
            continue
        steps = json.loads((CONFIGS / f"{name}.json").read_text())["steps"]
        train_h = steps / training[name]["steps_per_s"] / 3600
        call_ms = select_action[name]["all"]["mean"]
        eval_h = full.trials * full.episode_length * call_ms / 1e3 / 3600
        found[name] = {
            "train_steps": steps,
            "train_h_per_object": train_h,
            "eval_h_per_object": eval_h,
            "row_h": len(OBJECTS) * (train_h + eval_h),
        }
        print(
            f"  {name}: train {steps} steps {train_h:.1f} h + evaluate {eval_h:.2f} h per object "
            f"(mean select_action {call_ms:.2f} ms) = {found[name]['row_h']:.0f} h for the row"
        )
    return found


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--frames", type=int, default=900_000)
    parser.add_argument("--queries", type=int, default=2400)
    parser.add_argument("--train-steps", type=int, default=600)
    parser.add_argument(
        "--num-workers", type=int, default=None, help="lerobot-train's (default: the config's)"
    )
    parser.add_argument("--train-steps-short", type=int, default=100, help="noise_bc's shorter run")
    parser.add_argument(
        "--chunk-policies",
        nargs="*",
        default=["act", "diffusion"],
        choices=["act", "diffusion"],
        help="LeRobot's chunking policies to measure from configs/<name>.json (none: only the paper's)",
    )
    parser.add_argument(
        "--chunk-train-steps", type=int, default=6, help="lerobot-train steps of each chunking policy"
    )
    parser.add_argument("--skip-train", action="store_true")
    parser.add_argument("--out", type=Path, help="write the results as JSON here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    datasets.disable_progress_bars()
    results = {"select_action": bench_select_action(args.frames, args.queries, args.chunk_policies)}
    if not args.skip_train:
        results["train"] = bench_training(
            args.train_steps,
            args.train_steps_short,
            args.num_workers,
            args.chunk_policies,
            args.chunk_train_steps,
        )
        results["paper_scale"] = paper_scale(results["select_action"], results["train"], args.chunk_policies)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
