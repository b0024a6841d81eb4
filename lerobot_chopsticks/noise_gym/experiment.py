"""Paper Fig. 5: BC with vs. without state-noise injection on gymnasium MuJoCo tasks.

Per task: the project's expert records ``n_demos`` episodes (env seeds 0 .. n_demos - 1);
``n_seeds`` agents are trained on them without noise and ``n_seeds`` with noise, agent i of
both conditions under seed ``seed_offset + i`` (same initial weights, same batches: the
pairing of the t-test); every agent and the expert are evaluated on the same episodes (env
seeds ``eval_seed_offset + k``), disjoint from the demonstrations. An agent's score is its
mean return over those episodes. Seeds and episodes used to choose ``eta`` must differ from
the ones reported (see experiments/noise_gym.py --validate).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lerobot_chopsticks.noise_gym.bc import single_torch_thread, train_bc
from lerobot_chopsticks.noise_gym.experts import make_expert
from lerobot_chopsticks.noise_gym.rollout import rollout
from lerobot_chopsticks.noise_gym.stats import paired_ttest

TASKS = ("InvertedPendulum-v5", "InvertedDoublePendulum-v5", "Reacher-v5")
# Demonstrations per task: few enough that plain BC falls clearly short of the expert (the
# regime the paper addresses), judged on validation seeds. Episodes last 1000, 1000, 50 steps.
N_DEMOS = {"InvertedPendulum-v5": 5, "InvertedDoublePendulum-v5": 10, "Reacher-v5": 20}
# Noise scale per task: the eta with the best mean return with noise on validation agents and
# episodes (`experiments/noise_gym.py --size quick --validate 0.1,0.3,1,3`; 3 seeds each), never
# on the reported ones. Validation means without noise / eta 0.1, 0.3, 1, 3:
# IP 56.6 / 369, 68.0, 405, 79.7; IDP 1366 / 1169, 1918, 315, 271; Reacher -7.51 / -6.40, -6.61, -6.73, -6.42.
ETA = {"InvertedPendulum-v5": 1.0, "InvertedDoublePendulum-v5": 0.3, "Reacher-v5": 0.1}
EVAL_SEED_OFFSET = 10_000
PRESETS = {  # the sizes of experiments/noise_gym.py and of the reproduction pipeline
    "tiny": {"n_demos": 1, "n_seeds": 2, "train_steps": 20, "n_eval_episodes": 2},
    "quick": {"n_demos": N_DEMOS, "n_seeds": 5, "train_steps": 3000, "n_eval_episodes": 10},
    "full": {"n_demos": N_DEMOS, "n_seeds": 5, "train_steps": 10_000, "n_eval_episodes": 20},
}


def run_noise_experiment(
    out_dir: Path,
    tasks: Sequence[str] = TASKS,
    n_demos: int | Mapping[str, int] = N_DEMOS,
    n_seeds: int = 5,
    train_steps: int = 3000,
    n_eval_episodes: int = 10,
    eta: float | Mapping[str, float] = ETA,
    fraction: float = 0.2,
    seed_offset: int = 0,
    eval_seed_offset: int = EVAL_SEED_OFFSET,
) -> dict:
    """Run the comparison, write ``noise_gym.json`` and ``noise_gym.png`` into ``out_dir``, return the dict.

    ``n_demos`` and ``eta`` are one value for all tasks or one per task. Non-finite t or p
    (all pairs equal) are written as null.
    """
    if n_seeds < 2:
        raise ValueError(f"n_seeds must be >= 2 for a paired t-test, got {n_seeds}")
    experts = {task: make_expert(task) for task in tasks}  # fails early on an unknown task
    n_demos_of = _per_task(n_demos, tasks, "n_demos")
    eta_of = _per_task(eta, tasks, "eta")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    eval_seeds = range(eval_seed_offset, eval_seed_offset + n_eval_episodes)
    agent_seeds = list(range(seed_offset, seed_offset + n_seeds))
    results: dict[str, dict] = {}
    with single_torch_thread(), tqdm(total=2 * n_seeds * len(tasks), desc="noise_gym", unit="agent") as bar:
        for task in tasks:
            expert = experts[task]
            demos = rollout(task, expert, range(n_demos_of[task]), record=True)
            expert_eval = rollout(task, expert, eval_seeds).returns
            scores: dict[str, list[float]] = {"without_noise": [], "with_noise": []}
            for seed in agent_seeds:
                for condition, cond_eta in (("without_noise", 0.0), ("with_noise", eta_of[task])):
                    bar.set_postfix_str(f"{task} seed={seed} {condition}")
                    agent = train_bc(demos.states, demos.actions, seed, cond_eta, train_steps, fraction)
                    scores[condition].append(float(rollout(task, agent, eval_seeds).returns.mean()))
                    bar.update()
            test = paired_ttest(scores["with_noise"], scores["without_noise"])
            results[task] = {
                "n_demos": n_demos_of[task],
                "n_demo_samples": len(demos.states),
                "eta": eta_of[task],
                "expert_return_mean": float(expert_eval.mean()),
                "expert_return_std": float(expert_eval.std(ddof=1)) if len(expert_eval) > 1 else 0.0,
                "seeds": agent_seeds,
                **scores,
                "mean_without_noise": float(np.mean(scores["without_noise"])),
                "std_without_noise": float(np.std(scores["without_noise"], ddof=1)),
                "mean_with_noise": float(np.mean(scores["with_noise"])),
                "std_with_noise": float(np.std(scores["with_noise"], ddof=1)),
                "mean_diff": test.mean_diff,
                "t": _finite_or_none(test.t),
                "p": _finite_or_none(test.p),
                "n": test.n,
            }
    summary = {
        "config": {
            "tasks": list(tasks),
            "n_seeds": n_seeds,
            "train_steps": train_steps,
            "n_eval_episodes": n_eval_episodes,
            "fraction": fraction,
            "seed_offset": seed_offset,
            "eval_seed_offset": eval_seed_offset,
        },
        "tasks": results,
        "wall_s": round(time.perf_counter() - start, 1),
    }
    # each file appears whole or not at all (written aside, then renamed)
    plot_results(summary, out_dir / "noise_gym.png.tmp")
    (out_dir / "noise_gym.png.tmp").replace(out_dir / "noise_gym.png")
    (out_dir / "noise_gym.json.tmp").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    (out_dir / "noise_gym.json.tmp").replace(out_dir / "noise_gym.json")
    return summary


def plot_results(summary: dict, path: Path) -> None:
    """One panel per task: mean return over seeds without and with noise (error bar: std), each
    seed's pair as joined dots, the expert's mean return dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = summary["tasks"]
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.2 * len(tasks), 3.4), squeeze=False)
    for ax, (task, r) in zip(axes[0], tasks.items(), strict=True):
        means = [r["mean_without_noise"], r["mean_with_noise"]]
        stds = [r["std_without_noise"], r["std_with_noise"]]
        ax.bar([0, 1], means, yerr=stds, capsize=6, color=["tab:gray", "tab:blue"])
        for pair in zip(r["without_noise"], r["with_noise"], strict=True):
            ax.plot([0, 1], pair, color="k", alpha=0.4, marker="o", markersize=3, linewidth=0.8)
        ax.axhline(r["expert_return_mean"], color="k", linestyle="--", linewidth=1, label="expert")
        ax.set_xticks([0, 1], ["BC", f"BC + noise\n(eta={r['eta']:g})"])
        p = "n/a" if r["p"] is None else f"{r['p']:.3g}"
        ax.set_title(f"{task}\npaired t-test p = {p} (n={r['n']})", fontsize=9)
        ax.set_ylabel("mean return")
    axes[0][0].legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120, format="png")
    plt.close(fig)


def _per_task(value, tasks: Sequence[str], name: str) -> dict:
    if isinstance(value, Mapping):
        missing = [t for t in tasks if t not in value]
        if missing:
            raise ValueError(f"{name} has no value for tasks {missing}")
        return {t: value[t] for t in tasks}
    return dict.fromkeys(tasks, value)


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None
