"""Agent-to-agent spread on the Table I grid: more `lerobot-train` seeds of a run's rows (issue #11).

A row of Table I is one trained agent. On the validation placements, cube agents of one
configuration that differ only in their training seed succeed on 2 to 22 of 25 placements
(docs/BC_EXPLORATIONS.md section 9), more than any difference between rows. This trains more agents
of the given rows, each exactly as `reproduce` trains the row's own (its config, the run's data,
`lerobot-train`) but with ``--seed=S``, and evaluates each on the first pass over the grid: the
paper's 25 trials, the same placements and episode seeds as the run's own agent (seed 1000, the
configs' seed), whose first 25 trials join the summary.

    python experiments/agent_seeds.py --run outputs/full --agents bc_objc bc_objc_noise --seeds 1001 1002 1003
    OMP_NUM_THREADS=1 python experiments/agent_seeds.py --run outputs/full --agents bc_objc_noise --objects cube

A run may hold only data, e.g. DART demonstrations (``lerobot-chopsticks collect --dart_noise=...``
into ``<run>/data_dart/<object>``, beside a ``scale.json``): ``--agents bc_objc_dart --seeds 1000
1001`` then trains and tests that row's agents without the rest of the run.

(``OMP_NUM_THREADS=1`` beside other trainings: two-thread torch processes on two cores thrash.)
An ensemble row's agent of seed S (``ensemble``, ``ensemble_dart``, ...) is assembled as ``reproduce``
assembles the row's own, from that row's BC agent of seed S (BC+ObjC+Noise, DART's BC, ...; trained
first if it is not there) and the run's k-NN+ObjC (``<run>/train/knn_objc/<object>``).

Writes ``<run>/seeds/<agent>/<object>/s<seed>/`` (the checkpoint, ``train.log``, ``eval.json``)
and ``<run>/seeds/summary.json``; agents already evaluated are skipped (resumable).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

from lerobot_chopsticks.reproduce.evaluate import GRID_TRIALS
from lerobot_chopsticks.reproduce.pipeline import (
    CONFIGS_DIR,
    SCALES,
    eval_record,
    train_args,
)
from lerobot_chopsticks.reproduce.report import OBJECTS
from lerobot_chopsticks.reproduce.rows import ROWS
from lerobot_chopsticks.seeds import TRAINING_SEED, VALIDATION_START_SEED


def agent_dir(run: Path, agent: str, obj: str, seed: int) -> Path:
    return run / "seeds" / agent / obj / f"s{seed}"


def agent_checkpoint(run: Path, agent: str, obj: str, seed: int) -> Path:
    return agent_dir(run, agent, obj, seed) / "train" / "checkpoints" / "last" / "pretrained_model"


def read_or_write(path: Path, compute) -> dict:
    """The JSON record at ``path``, computed and written whole first if it is not there (resumable)."""
    if not path.is_file():
        record = compute()
        path.parent.mkdir(parents=True, exist_ok=True)
        path.with_suffix(".tmp").write_text(json.dumps(record, indent=1))
        path.with_suffix(".tmp").replace(path)
    return json.loads(path.read_text())


def validation_record(obj: str, checkpoint: Path, episodes: int, episode_length: int) -> dict:
    """A trained policy on ``episodes`` validation placements of ``obj``: uniform random, env seeds
    ``VALIDATION_START_SEED``, ``+1``, ... (never the grid), 25 envs at a time; for an ensemble,
    each episode's share of steps on which it followed the k-NN too."""
    from lerobot_chopsticks.envs import ChopsticksEnvConfig
    from lerobot_chopsticks.reproduce.evaluate import run_eval_policy

    env_cfg = ChopsticksEnvConfig(task=obj, placement="random", episode_length=episode_length)
    info = run_eval_policy(env_cfg, checkpoint, episodes, VALIDATION_START_SEED, min(episodes, GRID_TRIALS))
    record = {
        "object": obj,
        "policy": str(checkpoint),
        "successes": [bool(ep["success"]) for ep in info["per_episode"]],
        "env_seeds": [int(ep["seed"]) for ep in info["per_episode"]],
    }
    if "knn_share" in info:
        record["knn_share"] = [round(share, 4) for share in info["knn_share"]]
    return record


def train_and_evaluate(run: Path, agent: str, obj: str, seed: int) -> dict:
    """One more agent of ``agent`` on ``obj``: lerobot-train with ``--seed`` (an ensemble: assembled
    over that seed's agent of its BC row), then 25 grid trials."""
    from lerobot_chopsticks.reproduce.evaluate import evaluate_policy
    from lerobot_chopsticks.reproduce.pipeline import pretrained_path, run_training, save_ensemble

    out = agent_dir(run, agent, obj, seed)
    scale = SCALES[json.loads((run / "scale.json").read_text())["scale"]]
    checkpoint = agent_checkpoint(run, agent, obj, seed)
    if ROWS[agent].parts:
        (bc_agent, knn_agent), bc_from_agent = ROWS[agent].parts, ROWS[agent].own_bc_settings
        bc = agent_checkpoint(run, bc_agent, obj, seed)
        if not bc.is_dir():
            train_and_evaluate(run, bc_agent, obj, seed)
        knn = pretrained_path(run, knn_agent, obj)
        save_ensemble(CONFIGS_DIR / "ensemble.json", bc, knn, checkpoint, out / "train.log", bc_from_agent)
        command = f"save_ensemble(configs/ensemble.json, {bc}, {knn}, bc_from_agent={bc_from_agent})"
    else:
        args = [
            a for a in train_args(run, agent, obj, scale, CONFIGS_DIR) if not a.startswith("--output_dir")
        ]
        args += [f"--output_dir={out / 'train'}", f"--seed={seed}"]
        if not checkpoint.is_dir():
            run_training(args, out / "train.log", checkpoint)
        command = "lerobot-train " + " ".join(args)
    result = evaluate_policy(obj, checkpoint, GRID_TRIALS, scale.episode_length)
    record = {
        "agent": agent,
        "object": obj,
        "seed": seed,
        "successes": result.successes,
        "seeds": result.seeds,
        "command": command,
    }
    (out / "eval.json").write_text(json.dumps(record, indent=1))
    return record


def run_agent_successes(run: Path, agent: str, obj: str) -> list[bool] | None:
    """The run's own agent on the first grid pass (its first 25 trials); None if the run has not
    evaluated it (a run that holds only the data, e.g. a DART collection)."""
    path = eval_record(run, agent, obj)
    return json.loads(path.read_text())["successes"][:GRID_TRIALS] if path.is_file() else None


def summarise(run: Path, agents: list[str], seeds: list[int]) -> dict:
    """Per row and object: each agent's successes of 25; per row: each agent's pooled rate."""
    summary: dict = {}
    for agent in agents:
        per_object = {}
        for obj in OBJECTS:
            own = run_agent_successes(run, agent, obj)
            counts = {} if own is None else {TRAINING_SEED: sum(own)}
            for seed in seeds:
                path = agent_dir(run, agent, obj, seed) / "eval.json"
                if path.is_file():
                    counts[seed] = sum(json.loads(path.read_text())["successes"])
            if not counts:
                continue
            rates = 100 * np.array(list(counts.values())) / GRID_TRIALS
            per_object[obj] = {
                "of_25": counts,
                "mean": round(float(rates.mean()), 1),
                "sd": round(float(rates.std(ddof=1)), 1) if len(rates) > 1 else None,
            }
        # the seeds with an agent on every object (none if an object has no agent at all)
        complete = []
        if all(o in per_object for o in OBJECTS):
            complete = [
                s
                for s in per_object[OBJECTS[0]]["of_25"]
                if all(s in per_object[o]["of_25"] for o in OBJECTS)
            ]
        pooled = {
            s: round(100 * sum(per_object[o]["of_25"][s] for o in OBJECTS) / (GRID_TRIALS * len(OBJECTS)), 1)
            for s in complete
        }
        summary[agent] = {"objects": per_object, "pooled_by_seed": pooled}
    if "bc_objc" in summary and "bc_objc_noise" in summary:
        a, b = (list(summary[r]["pooled_by_seed"].values()) for r in ("bc_objc_noise", "bc_objc"))
        if len(a) > 1 and len(b) > 1:
            summary["noise_helps_bc_agent_level"] = {
                "test": "one-sided Mann-Whitney U over agents' pooled rates",
                "p": round(float(mannwhitneyu(a, b, alternative="greater").pvalue), 3),
            }
    return summary


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, required=True, help="a `lerobot-chopsticks reproduce` output")
    p.add_argument("--agents", nargs="+", default=["bc_objc", "bc_objc_noise"])
    p.add_argument("--seeds", nargs="+", type=int, default=[1001, 1002, 1003])
    p.add_argument("--objects", nargs="+", choices=OBJECTS, default=list(OBJECTS))
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args()
    jobs = [
        (agent, obj, seed)
        for seed in a.seeds
        for agent in a.agents
        for obj in a.objects
        if not (agent_dir(a.run, agent, obj, seed) / "eval.json").is_file()
    ]
    # The ensembles after the BCs they are assembled over, so that no BC is trained twice at once.
    phases = [[j for j in jobs if not ROWS[j[0]].parts], [j for j in jobs if ROWS[j[0]].parts]]
    context = multiprocessing.get_context("spawn")
    done = 0
    with ProcessPoolExecutor(a.workers, mp_context=context) as pool:
        for phase in phases:
            futures = [pool.submit(train_and_evaluate, a.run, *job) for job in phase]
            for future in as_completed(futures):
                record, done = future.result(), done + 1
                print(
                    f"[{done}/{len(jobs)}] {record['agent']} {record['object']} seed {record['seed']}: "
                    f"{sum(record['successes'])}/{GRID_TRIALS}",
                    flush=True,
                )
    summary = summarise(a.run, a.agents, a.seeds)
    target = a.run / "seeds" / "summary.json"
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
