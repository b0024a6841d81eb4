"""Choose a row's agent among training seeds on validation placements, then test it on the grid (issue #11).

One agent per row measures that agent: BC+ObjC+Noise agents on the same cube demonstrations that
differ only in their `lerobot-train` seed succeed on 5 to 22 of 25 placements, and an agent's
count on the validation placements is close to its count on the grid's first pass
(docs/BC_EXPLORATIONS.md section 16). This is the protocol that uses the spread: for each object,
the run's own agent (seed 1000) and the agents of ``--seeds`` (trained by agent_seeds.py exactly as
``reproduce`` trains the row, if not there yet) are rolled out on 25 validation placements
(uniform random, env seeds 200 000-200 024, never the grid); the agent with the most successes
(the lowest seed on a tie) is evaluated on the run's whole grid (the trials, placements and episode
seeds of Table I), and so is the ensemble assembled over it with the run's k-NN+ObjC as
``reproduce`` assembles the Ensemble row.

    OMP_NUM_THREADS=1 python experiments/select_on_validation.py --run outputs/full --seeds 1001 1002

Writes ``validation.json`` beside each candidate (``<run>/seeds/<agent>/<object>/s<seed>/``),
``<run>/seeds/selected/<object>/`` (the chosen agent's and its ensemble's grid evaluations, the
ensemble's checkpoint) and ``<run>/seeds/selected.json``; finished parts are skipped (resumable).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from agent_seeds import (
    agent_checkpoint,
    agent_dir,
    read_or_write,
    train_and_evaluate,
    validation_record,
)
from scipy.stats import fisher_exact

from lerobot_chopsticks.reproduce.evaluate import GRID_TRIALS
from lerobot_chopsticks.reproduce.pipeline import (
    CONFIGS_DIR,
    SCALES,
    eval_record,
    pretrained_path,
)
from lerobot_chopsticks.reproduce.report import OBJECTS, wilson
from lerobot_chopsticks.reproduce.rows import ENSEMBLE_KNN, ROWS
from lerobot_chopsticks.seeds import TRAINING_SEED, VALIDATION_START_SEED

AGENT = ROWS["ensemble"].parts[0]  # bc_objc_noise: the BC of the Ensemble row


def checkpoint(run: Path, obj: str, seed: int) -> Path:
    if seed == TRAINING_SEED:
        return pretrained_path(run, AGENT, obj)
    return agent_checkpoint(run, AGENT, obj, seed)


def validate(run: Path, obj: str, seed: int) -> dict:
    """The candidate of ``seed`` on ``obj`` (trained first if missing) on the validation placements."""
    if not checkpoint(run, obj, seed).is_dir():
        train_and_evaluate(run, AGENT, obj, seed)
    scale = SCALES[json.loads((run / "scale.json").read_text())["scale"]]

    def compute() -> dict:
        return {
            "seed": seed,
            **validation_record(obj, checkpoint(run, obj, seed), GRID_TRIALS, scale.episode_length),
        }

    return read_or_write(agent_dir(run, AGENT, obj, seed) / "validation.json", compute)


def test_chosen(run: Path, obj: str, seed: int) -> dict:
    """The chosen agent and the ensemble over it on the run's whole grid."""
    from lerobot_chopsticks.reproduce.evaluate import evaluate_policy
    from lerobot_chopsticks.reproduce.pipeline import save_ensemble

    scale = SCALES[json.loads((run / "scale.json").read_text())["scale"]]
    out = run / "seeds" / "selected" / obj
    results = {}
    for row in (AGENT, "ensemble"):
        if seed == TRAINING_SEED:  # the run's own agents: Table I's trials
            results[row] = json.loads(eval_record(run, row, obj).read_text())["successes"]
            continue
        policy = checkpoint(run, obj, seed)
        if row == "ensemble":
            policy = out / "ensemble"
            if not policy.is_dir():
                knn = pretrained_path(run, ENSEMBLE_KNN, obj)
                save_ensemble(
                    CONFIGS_DIR / "ensemble.json",
                    checkpoint(run, obj, seed),
                    knn,
                    policy,
                    out / "ensemble.log",
                )

        def compute(policy=policy) -> dict:
            return {"successes": evaluate_policy(obj, policy, scale.trials, scale.episode_length).successes}

        results[row] = read_or_write(out / f"{row}_s{seed}.json", compute)["successes"]
    return results


def rate(successes: list[bool]) -> dict:
    k, n = sum(successes), len(successes)
    low, high = wilson(k, n)
    return {
        "successes": k,
        "trials": n,
        "percent": round(100 * k / n, 1),
        "wilson_95": [round(low, 1), round(high, 1)],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, required=True, help="a `lerobot-chopsticks reproduce` output")
    p.add_argument(
        "--seeds", nargs="+", type=int, default=[1001, 1002], help="candidates beside the run's own"
    )
    p.add_argument("--objects", nargs="+", choices=OBJECTS, default=list(OBJECTS))
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args()
    candidates = [TRAINING_SEED, *a.seeds]
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(a.workers, mp_context=context) as pool:
        jobs = {(obj, s): pool.submit(validate, a.run, obj, s) for obj in a.objects for s in candidates}
        validation = {key: sum(job.result()["successes"]) for key, job in jobs.items()}
        chosen = {obj: max(candidates, key=lambda s: (validation[obj, s], -s)) for obj in a.objects}
        for obj, seed in chosen.items():
            print(
                f"{obj}: validation {[validation[obj, s] for s in candidates]} of 25 -> seed {seed}",
                flush=True,
            )
        tested = {obj: pool.submit(test_chosen, a.run, obj, seed) for obj, seed in chosen.items()}
        tested = {obj: job.result() for obj, job in tested.items()}
    summary: dict = {"candidates": candidates, "validation_start_seed": VALIDATION_START_SEED, "objects": {}}
    for obj in a.objects:
        run_own = {
            row: json.loads(eval_record(a.run, row, obj).read_text())["successes"] for row in tested[obj]
        }
        summary["objects"][obj] = {
            "validation_of_25": {s: validation[obj, s] for s in candidates},
            "chosen_seed": chosen[obj],
            **{f"{row}_chosen": rate(tested[obj][row]) for row in tested[obj]},
            **{f"{row}_run": rate(run_own[row]) for row in run_own},
        }
    if set(a.objects) == set(OBJECTS):
        for row in (AGENT, "ensemble"):
            chosen_all = [x for obj in OBJECTS for x in tested[obj][row]]
            run_all = [
                x
                for obj in OBJECTS
                for x in json.loads(eval_record(a.run, row, obj).read_text())["successes"]
            ]
            table = [
                [sum(chosen_all), len(chosen_all) - sum(chosen_all)],
                [sum(run_all), len(run_all) - sum(run_all)],
            ]
            summary[f"pooled_{row}"] = {
                "chosen": rate(chosen_all),
                "run": rate(run_all),
                "fisher_two_sided_p": float(fisher_exact(table)[1]),
            }
    target = a.run / "seeds" / "selected.json"
    target.write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
