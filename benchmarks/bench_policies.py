"""Latency of the policies' select_action and lerobot-train throughput of noise_bc (issue #5).

1. select_action with pre- and post-processing, batch 1, on CPU (torch.set_num_threads(1)), over
   synthetic pick demonstrations (tests/policy_helpers.py) of ``--frames`` frames (default 900k,
   the paper's 3 x 500 x 600): p50 and p90 of ``--queries`` steps of held-out episodes, replayed
   after reset(), for noise_bc, knn and bc_knn_ensemble (object frame), each beside a bare torch
   forward of the same MLP (the floor). Weights are untrained: latency does not depend on them.
2. lerobot-train steps/s of configs/bc_objc_noise.json at batch 256 on a synthetic dataset: in
   the steady state (LeRobot's own update_s + data_s of its last log window) and from the
   wall-clock difference of two runs (``--train-steps`` and 100 steps, which cancels start-up but
   not the variable start-up of data-loader workers), against a bare in-memory loop of the same
   model, loss and noise (Adam, random batches of 256 from a tensor).

    .venv/bin/python benchmarks/bench_policies.py [--frames 900000] [--train-steps 600] [--num-workers 0]
        [--skip-train]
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from lerobot.configs import FeatureType, PolicyFeature  # noqa: E402
from lerobot.policies.factory import make_pre_post_processors  # noqa: E402
from lerobot.utils.constants import ACTION, OBS_STATE  # noqa: E402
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

EPISODE_LENGTH = 600
FEATURES = {
    "input_features": {OBS_STATE: PolicyFeature(FeatureType.STATE, (11,))},
    "output_features": {ACTION: PolicyFeature(FeatureType.ACTION, (8,))},
}


def demonstrations(n_frames: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    episodes = synthetic_episodes(math.ceil(n_frames / EPISODE_LENGTH), EPISODE_LENGTH, seed)
    states = torch.from_numpy(np.concatenate([s for s, _ in episodes])[:n_frames]).float()
    actions = torch.from_numpy(np.concatenate([a for _, a in episodes])[:n_frames]).float()
    return states, actions


def percentiles_ms(times_ns: list[int]) -> tuple[float, float]:
    p50, p90 = np.percentile(np.asarray(times_ns) / 1e6, [50, 90])
    return float(p50), float(p90)


def time_select_action(policy, queries: torch.Tensor) -> tuple[float, float]:
    """p50 / p90 (ms) of pre-processor + select_action + post-processor, one state at a time."""
    pre, post = make_pre_post_processors(policy.config)
    policy.eval()
    times = []
    with torch.inference_mode():
        for step, state in enumerate(queries):
            if step % EPISODE_LENGTH == 0:
                policy.reset()
            start = time.perf_counter_ns()
            post(policy.select_action(pre({OBS_STATE: state})))
            times.append(time.perf_counter_ns() - start)
    return percentiles_ms(times[10:])


def time_bare_forward(mlp: torch.nn.Module, queries: torch.Tensor) -> tuple[float, float]:
    times = []
    with torch.inference_mode():
        for state in queries:
            start = time.perf_counter_ns()
            mlp(state[None])
            times.append(time.perf_counter_ns() - start)
    return percentiles_ms(times[10:])


def bench_select_action(n_frames: int, n_queries: int) -> None:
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
    print(f"\nselect_action, batch 1, pre + post included, {n_queries} steps, 1 torch thread (ms)")
    print(f"{'policy':18}{'p50':>8}{'p90':>8}{'target p50':>12}{'bare MLP p50':>14}")
    for policy in (bc, knn, ensemble):
        p50, p90 = time_select_action(policy, queries)
        print(f"{policy.name:18}{p50:8.3f}{p90:8.3f}{targets[policy.name]:12.1f}{floor[0]:14.3f}")
    reports = ensemble.episode_reports
    if reports:
        share = np.mean([r["knn_fraction"] for r in reports])
        print(f"(the ensemble followed the k-NN on {100 * share:.0f}% of these steps)")


def lerobot_train(dataset, steps: int, num_workers: int, out: Path) -> tuple[float, str]:
    """Wall-clock seconds of one lerobot-train run of configs/bc_objc_noise.json, and its log."""
    command = [
        str(Path(sys.executable).parent / "lerobot-train"),
        f"--config_path={ROOT / 'configs' / 'bc_objc_noise.json'}",
        f"--dataset.repo_id={dataset.repo_id}",
        f"--dataset.root={dataset.root}",
        f"--steps={steps}",
        "--batch_size=256",
        f"--num_workers={num_workers}",
        f"--log_freq={min(steps, 200)}",
        f"--output_dir={out}",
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
    start = time.perf_counter()
    for _ in range(steps):
        rows = torch.randint(len(states), (256,))
        loss, _ = bc_loss(policy.network, policy.config, policy.noise_dims, states[rows], actions[rows], True)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return steps / (time.perf_counter() - start)


def bench_training(train_steps: int, num_workers: int | None) -> None:
    if num_workers is None:
        num_workers = json.loads((ROOT / "configs" / "bc_objc_noise.json").read_text())["num_workers"]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        dataset = make_dataset(Path(tmp) / "ds", n_episodes=20, length=300)
        print(f"\ntraining dataset: {dataset.num_frames} frames ({time.perf_counter() - t0:.0f} s)")
        short, _ = lerobot_train(dataset, 100, num_workers, Path(tmp) / "short")
        long, log = lerobot_train(dataset, train_steps, num_workers, Path(tmp) / "long")
        bare = bare_loop_steps_per_s(dataset, 2000)
    wall = (train_steps - 100) / (long - short)
    steady, update, data = steady_steps_per_s(log)
    print(f"lerobot-train noise_bc (configs/bc_objc_noise.json), batch 256, num_workers {num_workers}:")
    print(
        f"  steady state (LeRobot's last log window): {steady:.1f} steps/s = 1 / (update {update * 1e3:.1f} ms + data {data * 1e3:.1f} ms)"
    )
    print(
        f"  wall clock, runs of {train_steps} and 100 steps ({long:.1f} s - {short:.1f} s): {wall:.1f} steps/s"
    )
    print(f"bare in-memory loop, same model, loss and noise: {bare:.1f} steps/s")
    print(f"ratio (target >= 0.5): {steady / bare:.3f} steady state, {wall / bare:.3f} wall clock")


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
    parser.add_argument("--skip-train", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    datasets.disable_progress_bars()
    bench_select_action(args.frames, args.queries)
    if not args.skip_train:
        bench_training(args.train_steps, args.num_workers)


if __name__ == "__main__":
    main()
