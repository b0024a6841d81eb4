"""Paper Fig. 5: BC with vs. without state-noise injection on gymnasium MuJoCo tasks.

Per task the demonstrations are the CS285 expert data as given (``"data"``), or ``n`` episodes
of the task's expert on env seeds 0 .. n - 1 (an int; the analytic tasks' only source).
``n_seeds`` agents are trained without noise and ``n_seeds`` with noise, agent i of both
conditions under seed ``seed_offset + i`` (same initial weights, same batches: the pairing of
the t-test); every agent and the expert are evaluated on the same episodes (env seeds
``eval_seed_offset + k``), disjoint from the demonstrations. An agent's score is its mean
return over those episodes. Seeds and episodes used to choose ``eta`` must differ from the
reported ones (see experiments/noise_gym.py --validate).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from scipy import stats
from tqdm import tqdm

from lerobot_chopsticks.noise_gym.bc import NOISE_SCALES, single_torch_thread, train_bc
from lerobot_chopsticks.noise_gym.cs285 import REFERENCE_DIR, load_expert_data
from lerobot_chopsticks.noise_gym.rollout import rollout
from lerobot_chopsticks.noise_gym.tasks import PAPER_TASKS, get_task

TASKS = PAPER_TASKS
# Analytic tasks: few demonstrations, so that plain BC falls clearly short of the expert.
DEMOS = dict.fromkeys(PAPER_TASKS, "data") | {
    "InvertedPendulum-v5": 5,
    "InvertedDoublePendulum-v5": 10,
    "Reacher-v5": 20,
}
# Noise scale per task (noise_scale "std"): the eta with the best mean return with noise on
# validation agents and episodes, never on the reported ones (`experiments/noise_gym.py --size
# quick --validate 0.01,0.03,0.1,0.3,1 --validation-seeds 2`; the sweep is in docs/RESULTS.md).
ETA = {
    "Ant-v4": 0.03,
    "HalfCheetah-v5": 0.01,
    "Hopper-v5": 0.1,
    "Walker2d-v5": 0.01,
    "Humanoid-v4": 0.1,  # not used: no data, and its expert fails (docs/RESULTS.md)
    "InvertedPendulum-v5": 1.0,
    "InvertedDoublePendulum-v5": 0.3,
    "Reacher-v5": 0.1,
}
EVAL_SEED_OFFSET = 10_000
PRESETS = {  # the sizes of experiments/noise_gym.py and of the reproduction pipeline
    "tiny": {"n_seeds": 2, "train_steps": 20, "n_eval_episodes": 1},
    "quick": {"n_seeds": 5, "train_steps": 3000, "n_eval_episodes": 3},
    "full": {"n_seeds": 5, "train_steps": 10_000, "n_eval_episodes": 10},
}


def run_noise_experiment(
    out_dir: Path,
    tasks: Sequence[str] = TASKS,
    demos: str | int | Mapping[str, str | int] = DEMOS,
    n_seeds: int = 5,
    train_steps: int = 3000,
    n_eval_episodes: int = 3,
    eta: float | Mapping[str, float] = ETA,
    noise_scale: str = "std",
    fraction: float = 0.2,
    seed_offset: int = 0,
    eval_seed_offset: int = EVAL_SEED_OFFSET,
    reference_dir: Path = REFERENCE_DIR,
) -> dict:
    """Run the comparison, write ``noise_gym.json`` and ``noise_gym.png`` into ``out_dir``, return the dict.

    ``demos`` and ``eta`` are one value for all tasks or one per task. A task asked for
    ``"data"`` that has no data file (Humanoid) gets its expert evaluated and no agents
    (``"agents": null``). Non-finite t or p (all pairs equal) are written as null.
    """
    if n_seeds < 2:
        raise ValueError(f"n_seeds must be >= 2 for a paired t-test, got {n_seeds}")
    if noise_scale not in NOISE_SCALES:
        raise ValueError(f"noise_scale must be one of {NOISE_SCALES}, got {noise_scale!r}")
    specs = {name: get_task(name, reference_dir) for name in tasks}  # fails early on an unknown task
    demos_of = _per_task(demos, tasks, "demos")
    eta_of = _per_task(eta, tasks, "eta")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    eval_seeds = range(eval_seed_offset, eval_seed_offset + n_eval_episodes)
    agent_seeds = list(range(seed_offset, seed_offset + n_seeds))
    results: dict[str, dict] = {}
    with single_torch_thread(), tqdm(total=2 * n_seeds * len(tasks), desc="noise_gym", unit="agent") as bar:
        for name in tasks:
            task = specs[name]
            expert = task.make_expert()
            expert_eval = rollout(task.env_id, expert, eval_seeds, env_kwargs=task.env_kwargs).returns
            r = {
                "env_kwargs": dict(task.env_kwargs),
                "eta": eta_of[name],
                "expert_returns": expert_eval.tolist(),
                "expert_return_mean": float(expert_eval.mean()),
                "expert_return_std": float(expert_eval.std(ddof=1)) if len(expert_eval) > 1 else 0.0,
            }
            results[name] = r
            source = demos_of[name]
            if source == "data" and task.data is None:
                r |= {"demos": "no expert data file", "agents": None}
                bar.update(2 * n_seeds)
                continue
            if source == "data":
                data = load_expert_data(task.data)
                states, actions = data.states, data.actions
                r |= {"demos": f"{task.data.name} as given", "demo_returns": data.returns.tolist()}
            else:
                rec = rollout(
                    task.env_id, expert, range(int(source)), record=True, env_kwargs=task.env_kwargs
                )
                states, actions = rec.states, rec.actions
                r |= {
                    "demos": f"{int(source)} expert episodes (env seeds 0-{int(source) - 1})",
                    "demo_returns": rec.returns.tolist(),
                }
            scores: dict[str, list[float]] = {"without_noise": [], "with_noise": []}
            for seed in agent_seeds:
                for condition, cond_eta in (("without_noise", 0.0), ("with_noise", eta_of[name])):
                    bar.set_postfix_str(f"{name} seed={seed} {condition}")
                    agent = train_bc(states, actions, seed, cond_eta, train_steps, fraction, noise_scale)
                    returns = rollout(task.env_id, agent, eval_seeds, env_kwargs=task.env_kwargs).returns
                    scores[condition].append(float(returns.mean()))
                    bar.update()
            test = stats.ttest_rel(scores["with_noise"], scores["without_noise"])
            r |= {
                "n_demo_samples": len(states),
                "seeds": agent_seeds,
                "agents": scores,
                "mean_without_noise": float(np.mean(scores["without_noise"])),
                "std_without_noise": float(np.std(scores["without_noise"], ddof=1)),
                "mean_with_noise": float(np.mean(scores["with_noise"])),
                "std_with_noise": float(np.std(scores["with_noise"], ddof=1)),
                "mean_diff": float(np.mean(np.subtract(scores["with_noise"], scores["without_noise"]))),
                "t": _finite_or_none(float(test.statistic)),
                "p": _finite_or_none(float(test.pvalue)),
            }
    summary = {
        "config": {
            "tasks": list(tasks),
            "n_seeds": n_seeds,
            "train_steps": train_steps,
            "n_eval_episodes": n_eval_episodes,
            "noise_scale": noise_scale,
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
    seed's pair as joined dots, the expert's mean return dashed; a task without agents shows
    only the expert's line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = summary["tasks"]
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.2 * len(tasks), 3.4), squeeze=False)
    for ax, (task, r) in zip(axes[0], tasks.items(), strict=True):
        ax.axhline(r["expert_return_mean"], color="k", linestyle="--", linewidth=1, label="expert")
        ax.set_ylabel("mean return")
        if r["agents"] is None:
            ax.set_title(f"{task}\n{r['demos']}: no agents", fontsize=9)
            ax.set_xticks([])
            continue
        means = [r["mean_without_noise"], r["mean_with_noise"]]
        stds = [r["std_without_noise"], r["std_with_noise"]]
        ax.bar([0, 1], means, yerr=stds, capsize=6, color=["tab:gray", "tab:blue"])
        for pair in zip(r["agents"]["without_noise"], r["agents"]["with_noise"], strict=True):
            ax.plot([0, 1], pair, color="k", alpha=0.4, marker="o", markersize=3, linewidth=0.8)
        ax.set_xticks([0, 1], ["BC", f"BC + noise\n(eta={r['eta']:g})"])
        p = "n/a" if r["p"] is None else f"{r['p']:.3g}"
        ax.set_title(f"{task}\npaired t-test p = {p} (n={len(r['seeds'])})", fontsize=9)
    axes[0][0].legend(loc="best", fontsize=8)
    fig.suptitle(f"noise: std = eta * sigma_hat, sigma_hat = {summary['config']['noise_scale']}", fontsize=9)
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
