"""Ensemble switch rules compared on validation placements, training seeds as the unit (issue #29, item 2).

The paper's switch (the distance to the demonstrations) cannot see the cube's failure: BC fails
inside the data, and the ensemble follows the k-NN on 0.3-0.4 % of the steps. This assembles, for
each BC+ObjC+Noise agent of ``--seeds`` (trained first, as ``reproduce`` trains the row, if the run
lacks it) and the run's k-NN+ObjC, one ensemble per rule of ``--variants`` (``distance``, ``stall``
or ``stall:N`` with ``stall_steps`` = N, ``disagreement:M`` / ``either:M`` with ``disagreement_m`` = M
metres; ``BCKnnEnsembleConfig.switch``)
and rolls each out on ``--episodes`` validation placements (uniform random, env seeds 200 000, ...,
never the grid), beside its two parts alone.

    OMP_NUM_THREADS=1 python experiments/ensemble_switch.py --run outputs/full --objects cube \
        --seeds 1000 1001 1002 1003 1004 --variants distance disagreement:0.003 either:0.003

With ``--grid`` the same agents play the Table I grid's first pass (25 trials) instead: the test
set, for the rule chosen on validation and its parts.

A ``--run`` directory without a run in it gets what the experiment reads first, as ``reproduce``
makes it at the paper's scale: the demonstrations of each object and the k-NN+ObjC.

Writes ``<run>/switch/<variant>/<object>/s<seed>/`` (the checkpoint, ``validation_<episodes>.json``
or ``grid.json``; skipped when there: resumable) and
``<run>/switch/summary_<validation_<episodes> or grid>_<objects>.json`` (and its figure, ``.png``):
per variant and object each agent's count, the pooled rate with its Wilson interval, and against the paper's rule the
agents it beats and loses to and the exact McNemar p over the paired trials; under ``all objects``,
per variant, the objects pooled with the training seed as the unit (Table I's bootstrap interval)
and its probability of improvement over each part alone.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from agent_seeds import read_or_write, validation_record
from scipy.stats import binomtest

from lerobot_chopsticks.reproduce import seed_stats
from lerobot_chopsticks.reproduce.evaluate import GRID_TRIALS, evaluate_policy
from lerobot_chopsticks.reproduce.pipeline import (
    CONFIGS_DIR,
    SCALES,
    collect,
    dataset_dir,
    pretrained_path,
    run_training,
    save_ensemble,
    train,
    train_args,
)
from lerobot_chopsticks.reproduce.report import wilson
from lerobot_chopsticks.reproduce.rows import ENSEMBLE_KNN, ROWS
from lerobot_chopsticks.seeds import TRAINING_SEED

BC = ROWS["ensemble"].parts[0]  # bc_objc_noise
PARTS = ("bc", "knn")  # the ensemble's parts alone, as variants of the summary


def scale_of(run: Path):
    return SCALES[json.loads((run / "scale.json").read_text())["scale"]]


def prepare(run: Path, objects: list[str], workers: int) -> None:
    """What a paper-scale ``reproduce`` run would hold and this reads: demonstrations, k-NN+ObjC."""
    if not (run / "scale.json").is_file():
        run.mkdir(parents=True, exist_ok=True)
        (run / "scale.json").write_text(json.dumps({"scale": "full"}))
    for obj in objects:
        if not dataset_dir(run, obj).is_dir():
            collect(run, obj, scale_of(run), workers)
        if not pretrained_path(run, ENSEMBLE_KNN, obj).is_dir():
            train(run, ENSEMBLE_KNN, obj, scale_of(run), CONFIGS_DIR, TRAINING_SEED)


def bc_checkpoint(run: Path, obj: str, seed: int) -> Path:
    """The run's BC+ObjC+Noise agent of ``seed``, trained first if the run lacks it."""
    checkpoint = pretrained_path(run, BC, obj, seed)
    if not checkpoint.is_dir():
        args = train_args(run, BC, obj, scale_of(run), CONFIGS_DIR, seed)
        run_training(args, run / "logs" / f"train_{BC}_{obj}_seed{seed}.log", checkpoint)
    return checkpoint


def variant_config(variant: str, target: Path) -> Path:
    """``configs/ensemble.json`` with the variant's switch, written into ``target``."""
    switch, _, value = variant.partition(":")
    config = json.loads((CONFIGS_DIR / "ensemble.json").read_text())
    config["policy"]["switch"] = switch
    if value and switch == "stall":
        config["policy"]["stall_steps"] = int(value)
    elif value:
        config["policy"]["disagreement_m"] = float(value)
    target.mkdir(parents=True, exist_ok=True)
    path = target / "ensemble.json"
    path.write_text(json.dumps(config, indent=1))
    return path


def validate(run: Path, variant: str, obj: str, seed: int, episodes: int, grid: bool = False) -> dict:
    """The variant's agent of ``seed`` on ``episodes`` validation placements, or with ``grid`` on the
    Table I grid's first pass (the test set: once the rule is chosen)."""
    out = run / "switch" / variant / obj / f"s{seed}"

    def compute() -> dict:
        checkpoint = agent(run, variant, obj, seed, out)
        if grid:
            result = evaluate_policy(obj, checkpoint, GRID_TRIALS, scale_of(run).episode_length)
            return {
                "variant": variant,
                "seed": seed,
                "successes": result.successes,
                "env_seeds": result.seeds,
            }
        record = validation_record(obj, checkpoint, episodes, scale_of(run).episode_length)
        return {"variant": variant, "seed": seed, **record}

    return read_or_write(out / ("grid.json" if grid else f"validation_{episodes}.json"), compute)


def agent(run: Path, variant: str, obj: str, seed: int, out: Path) -> Path:
    """The checkpoint of the variant's agent of ``seed``: a part alone, or the ensemble assembled."""
    if variant == "knn":
        return pretrained_path(run, ENSEMBLE_KNN, obj)
    if variant == "bc":
        return bc_checkpoint(run, obj, seed)
    checkpoint = out / "pretrained_model"
    if not checkpoint.is_dir():
        config = variant_config(variant, out)
        bc = bc_checkpoint(run, obj, seed)
        save_ensemble(config, bc, pretrained_path(run, ENSEMBLE_KNN, obj), checkpoint, out / "assemble.log")
    return checkpoint


def compare(records: list[dict], baseline: list[dict]) -> dict:
    """``records`` against the paper's rule's, agent by agent (same seeds) and trial by trial."""
    wins = sum(sum(r["successes"]) > sum(b["successes"]) for r, b in zip(records, baseline, strict=True))
    losses = sum(sum(r["successes"]) < sum(b["successes"]) for r, b in zip(records, baseline, strict=True))
    pairs = [
        (x, y)
        for r, b in zip(records, baseline, strict=True)
        for x, y in zip(r["successes"], b["successes"], strict=True)
    ]
    only_this, only_paper = sum(x and not y for x, y in pairs), sum(y and not x for x, y in pairs)
    p = binomtest(only_this, only_this + only_paper).pvalue if only_this + only_paper else 1.0
    return {
        "agents_better_same_worse": [wins, len(records) - wins - losses, losses],
        "trials_only_this_only_paper": [only_this, only_paper],
        "mcnemar_p": round(float(p), 4),
    }


def summarise(
    run: Path, variants: list[str], objects: list[str], seeds: list[int], episodes: int, grid: bool
) -> dict:
    summary, matrices = {}, {v: {} for v in variants}
    for obj in objects:
        per_variant = {
            v: [validate(run, v, obj, s, episodes, grid) for s in ([seeds[0]] if v == "knn" else seeds)]
            for v in variants
        }
        rows = {}
        for variant, records in per_variant.items():
            matrices[variant][obj] = seed_stats.outcomes(records)
            k = sum(sum(r["successes"]) for r in records)
            n = sum(len(r["successes"]) for r in records)
            row = {
                "per_agent": [sum(r["successes"]) for r in records],
                "pooled": f"{k}/{n}",
                "rate": round(100 * k / n, 1),
                "ci95": wilson(k, n),
            }
            if "knn_share" in records[0]:
                shares = [s for r in records for s in r["knn_share"]]
                row["knn_share_mean"] = round(sum(shares) / len(shares), 4)
            if variant not in (*PARTS, "distance") and "distance" in per_variant:
                row["against_distance"] = compare(records, per_variant["distance"])
            rows[variant] = row
        summary[obj] = rows
    return summary, over_objects(matrices)


def over_objects(matrices: dict[str, dict[str, np.ndarray]]) -> dict:
    """Per variant, every object pooled with the training seed as the unit: the mean and its
    two-level bootstrap interval (``reproduce/seed_stats.py``, as Table I's), each agent's rate, and
    the probability that it improves on each part alone (rliable's, over the per-object rates)."""
    pooled = {}
    for variant, per_object in matrices.items():
        row = seed_stats.summarise(list(per_object.values()))
        row["p_improvement_over"] = {
            part: seed_stats.probability_of_improvement(per_object, matrices[part])
            for part in PARTS
            if part in matrices and part != variant
        }
        pooled[variant] = row
    return pooled


def plot(summary: dict, episodes: int, placements: str, path: Path) -> None:
    """Per object, each variant's agents (dots, successes of ``episodes``) and pooled rate (bar)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(summary), figsize=(4.5 * len(summary), 3.6), squeeze=False)
    for ax, (obj, rows) in zip(axes[0], summary.items(), strict=True):
        for x, row in enumerate(rows.values()):
            ax.bar(x, row["rate"], color="0.85")
            ax.errorbar(
                x,
                row["rate"],
                yerr=[[row["rate"] - row["ci95"][0]], [row["ci95"][1] - row["rate"]]],
                color="0.4",
                capsize=3,
            )
            agents = [100 * k / episodes for k in row["per_agent"]]
            ax.scatter([x] * len(agents), agents, color="C0", zorder=3, s=14)
        ax.set_xticks(range(len(rows)), list(rows), rotation=30, ha="right")
        ax.set_ylim(0, 100)
        ax.set_title(obj)
        ax.set_ylabel("success (%)")
    fig.suptitle(
        f"{placements}: dots, each agent (training seed) on {episodes} trials; bars, every trial pooled "
        "with its 95 % Wilson interval",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", type=Path, required=True)
    parser.add_argument("--objects", nargs="+", default=["cube"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1000, 1001, 1002, 1003, 1004])
    parser.add_argument(
        "--variants", nargs="+", default=["bc", "knn", "distance", "disagreement:0.003", "either:0.003"]
    )
    parser.add_argument("--episodes", type=int, default=25)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--grid", action="store_true", help="the Table I grid's first pass (the test set)")
    args = parser.parse_args()

    prepare(args.run, args.objects, args.workers)
    # The BCs first (a variant's ensemble needs its seed's), then every rollout, in parallel.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.workers, mp_context=context) as pool:
        for obj in args.objects:
            list(pool.map(bc_checkpoint, [args.run] * len(args.seeds), [obj] * len(args.seeds), args.seeds))
        jobs = [
            (args.run, v, obj, s, args.episodes, args.grid)
            for obj in args.objects
            for v in args.variants
            for s in ([args.seeds[0]] if v == "knn" else args.seeds)
        ]
        list(pool.map(validate, *zip(*jobs, strict=True)))
    summary, pooled = summarise(args.run, args.variants, args.objects, args.seeds, args.episodes, args.grid)
    placements = "grid" if args.grid else f"validation_{args.episodes}"
    path = args.run / "switch" / f"summary_{placements}_{'_'.join(args.objects)}.json"
    path.write_text(json.dumps({**summary, "all objects": pooled}, indent=1))
    plot(summary, GRID_TRIALS if args.grid else args.episodes, placements, path.with_suffix(".png"))
    print(json.dumps(pooled, indent=1))


if __name__ == "__main__":
    main()
