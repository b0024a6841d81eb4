"""Rows compared on validation placements, several training seeds each (issue #11).

The grid is the test set: a lead seen there (docs/BC_EXPLORATIONS.md section 16: on the cube the
ensemble over DART's BC beat the ensemble over the paper's noise BC, 66 against 40 of 100) becomes
a choice only once it holds on placements that were never the grid. This rolls out the agents of
``--agents`` that agent_seeds.py trained (or trains them first, exactly as it does) on
``--episodes`` uniform-random validation placements (env seeds 200 000, 200 001, ...), the same
placements and episode seeds for every agent, so that two rows' agents of one training seed are
compared trial by trial.

    OMP_NUM_THREADS=1 python experiments/validate_rows.py --run outputs/dartx --agents bc_objc_noise ensemble bc_objc_dart ensemble_dart --objects cube --seeds 1000 1001 1002 1003 --episodes 50

Writes ``validation_<episodes>.json`` beside each agent's ``eval.json`` (skipped when there:
resumable) and ``<run>/seeds/validation_<episodes>_<objects>.json``: per row and object each
agent's count, the pooled rate with its 95 % Wilson interval, and for every pair of rows the trials
one wins and the other loses with the exact McNemar p (two-sided), and the Mann-Whitney p over the
agents; for an ensemble row whose BC row is among ``--agents``, its share of steps on which it
followed the k-NN, grouped by what it and its BC did on each trial (``handover_on_grid.py``'s
grouping).
"""

from __future__ import annotations

import argparse
import itertools
import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from agent_seeds import agent_checkpoint, agent_dir, read_or_write, train_and_evaluate, validation_record
from handover_on_grid import shares_by_outcome
from scipy.stats import binomtest, mannwhitneyu

from lerobot_chopsticks.reproduce.pipeline import SCALES
from lerobot_chopsticks.reproduce.report import OBJECTS, wilson
from lerobot_chopsticks.reproduce.rows import ROWS


def validate(run: Path, agent: str, obj: str, seed: int, episodes: int) -> dict:
    """The agent's validation record, computed (its agent trained first if missing) or read back."""

    def compute() -> dict:
        checkpoint = agent_checkpoint(run, agent, obj, seed)
        if not checkpoint.is_dir():
            train_and_evaluate(run, agent, obj, seed)
        scale = SCALES[json.loads((run / "scale.json").read_text())["scale"]]
        return {
            "agent": agent,
            "seed": seed,
            **validation_record(obj, checkpoint, episodes, scale.episode_length),
        }

    return read_or_write(agent_dir(run, agent, obj, seed) / f"validation_{episodes}.json", compute)


def mcnemar(a: list[bool], b: list[bool]) -> dict:
    """Trials ``a`` wins and ``b`` loses, the reverse, and the exact two-sided McNemar p."""
    won = sum(x and not y for x, y in zip(a, b, strict=True))
    lost = sum(y and not x for x, y in zip(a, b, strict=True))
    p = binomtest(won, won + lost).pvalue if won + lost else 1.0
    return {"won": won, "lost": lost, "mcnemar_p": round(float(p), 4)}


def summarise(records: dict, agents: list[str], objects: list[str], seeds: list[int]) -> dict:
    summary: dict = {}
    for obj in objects:

        def pooled(row: str, key: str, obj: str = obj) -> list:
            """``key`` of the records of the row's agents on ``obj``, seed after seed."""
            return [x for s in seeds for x in records[row, obj, s][key]]

        rows = {}
        for agent in agents:
            counts = {seed: sum(records[agent, obj, seed]["successes"]) for seed in seeds}
            trials = sum(len(records[agent, obj, seed]["successes"]) for seed in seeds)
            k = sum(counts.values())
            low, high = wilson(k, trials)
            rows[agent] = {
                "per_seed": counts,
                "pooled": f"{k}/{trials}",
                "percent": round(100 * k / trials, 1),
                "wilson_95": [round(low, 1), round(high, 1)],
            }
            bc = ROWS[agent].parts[0] if ROWS[agent].parts else None
            if bc in agents:
                rows[agent]["knn_share_against_its_bc"] = shares_by_outcome(
                    pooled(agent, "knn_share"), pooled(agent, "successes"), pooled(bc, "successes")
                )
        pairs = {}
        for a, b in itertools.combinations(agents, 2):
            pair = mcnemar(pooled(a, "successes"), pooled(b, "successes"))
            if len(seeds) > 1:
                agents_a, agents_b = rows[a]["per_seed"].values(), rows[b]["per_seed"].values()
                pair["mann_whitney_p_over_agents"] = round(
                    float(mannwhitneyu(list(agents_a), list(agents_b)).pvalue), 3
                )
            pairs[f"{a} vs {b}"] = pair
        summary[obj] = {"rows": rows, "pairs": pairs}
    return summary


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, required=True, help="a run directory of agent_seeds.py")
    p.add_argument("--agents", nargs="+", required=True)
    p.add_argument("--seeds", nargs="+", type=int, default=[1000, 1001, 1002, 1003])
    p.add_argument("--objects", nargs="+", choices=OBJECTS, default=list(OBJECTS))
    p.add_argument("--episodes", type=int, default=50, help="validation placements per agent")
    p.add_argument("--workers", type=int, default=1)
    a = p.parse_args()
    keys = list(itertools.product(a.agents, a.objects, a.seeds))
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(a.workers, mp_context=context) as pool:
        jobs = {key: pool.submit(validate, a.run, *key, a.episodes) for key in keys}
        records = {}
        for done, (key, job) in enumerate(jobs.items(), 1):
            records[key] = job.result()
            print(
                f"[{done}/{len(keys)}] {' '.join(map(str, key))}: {sum(records[key]['successes'])}/{a.episodes}",
                flush=True,
            )
    summary = {
        "validation_episodes": a.episodes,
        "env_seeds_from": records[keys[0]]["env_seeds"][0],
        **summarise(records, a.agents, a.objects, a.seeds),
    }
    target = a.run / "seeds" / f"validation_{a.episodes}_{'_'.join(a.objects)}.json"
    target.write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
