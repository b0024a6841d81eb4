"""Benchmark of the MuJoCo chopstick robot (issue #3): speed, IK, model error, expert success.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_sim.py --out outputs/bench_sim.json

Measures, in one run on one machine:
- ``env.step`` and ``ScriptedExpert.act`` times beside their floors from the same process:
  bare ``mujoco.mj_step`` x 5 on the same model, replaying env.step's controls and with the arm
  still, as ratios (floor / figure: 1 = no overhead), and the real-time factor; and env.step
  again along the same episodes with the IK's answers handed back (the ceiling of any IK speed-up);
- IK solve time p50/p99: the small-step solves of control (recorded from expert episodes,
  warm-started at the measured joints) and cold solves (plate targets from the home joints);
- the model error's tip position error over the plate workspace, for model_error_seed 0..9;
- the scripted expert's success rate over the 25-cell grid for each task, model error on,
  in a pool of ``--workers`` processes.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

from lerobot_chopsticks.objects import OBJECTS
from lerobot_chopsticks.sim.env import FPS, ChopsticksEnv, orientation_quat
from lerobot_chopsticks.sim.expert import ScriptedExpert
from lerobot_chopsticks.sim.kinematics import Kinematics
from lerobot_chopsticks.sim.scene import plate_of

TASKS = tuple(OBJECTS)
GRID_CELLS = 25


# --------------------------------------------------------------------------------- throughput
def bench_step(steps: int, reps: int, seed: int = 12) -> tuple[dict, list[tuple]]:
    """Time env.step along expert episodes against its floors, ``reps`` times in one process.

    Each repetition runs ``steps`` env steps with the expert's actions, then the floors on the
    same model: bare ``mj_step`` x env.substeps replaying the controls env.step set (the same
    physics, contacts included), and bare ``mj_step`` x env.substeps from the reset state with
    the controls left alone (the arm holding still: the issue's floor). The episodes are then run
    again with ``solve_ik`` handing back the answers it gave (the controls checked equal): env.step
    without the IK's cost, the best any faster IK could reach. Times are wall clock
    and this thread's CPU time (which leaves out the time other jobs of a loaded machine take
    the core); each figure is the median over the repetitions, each ratio the median of the
    repetitions' ratios. Returns them and the IK calls that control made (for the IK benchmark).
    """
    env = ChopsticksEnv(task="cube", placement="grid")
    ik_calls: list[tuple] = []
    solve = env.kinematics.solve_ik

    def recording_solve(position, quat, q_init, *args, **kwargs):
        ik_calls.append((np.array(position), np.array(quat), np.array(q_init)))
        answer = solve(position, quat, q_init, *args, **kwargs)
        answers.append((answer[0].copy(), answer[1]))
        return answer

    def replayed_solve(*args, **kwargs):
        q_target, residual = next(replayed)
        return q_target.copy(), residual

    def run_episodes(kind: str, row: dict) -> list[list]:
        """``steps`` env steps of mean-style expert episodes, timed into ``row``; their controls."""
        expert = ScriptedExpert("cube", seed=None)
        obs, _ = env.reset(seed=seed)
        episodes = [[]]
        for _ in range(steps):
            t0 = {c: f() for c, f in clocks.items()}
            action = expert.act(obs["agent_pos"])
            t1 = {c: f() for c, f in clocks.items()}
            obs, _, terminated, truncated, _ = env.step(action)
            t2 = {c: f() for c, f in clocks.items()}
            for c in clocks:
                row[f"act{kind}_{c}"] += t1[c] - t0[c]
                row[f"step{kind}_{c}"] += t2[c] - t1[c]
            episodes[-1].append(env.data.ctrl.copy())
            if terminated or truncated:
                obs, _ = env.reset(seed=seed)
                expert.reset(None)
                episodes.append([])
        return episodes

    clocks = {"wall": time.perf_counter, "cpu": time.thread_time}
    kinds = ("step", "act", "step_no_ik", "act_no_ik", "replay", "still")
    rows = []
    for _ in range(reps):
        row = dict.fromkeys((f"{what}_{clock}" for what in kinds for clock in clocks), 0.0)
        answers: list[tuple] = []
        env.kinematics.solve_ik = recording_solve
        episodes = run_episodes("", row)  # the controls of each episode, for the replay
        # The same episodes with the IK's answers handed back: what env.step costs with a free IK.
        replayed = iter(answers)
        env.kinematics.solve_ik = replayed_solve
        again = run_episodes("_no_ik", row)
        if len(again) != len(episodes) or not all(map(np.array_equal, again, episodes)):
            raise RuntimeError("the episodes with the IK's answers replayed took other controls")
        env.kinematics.solve_ik = solve

        data = mujoco.MjData(env.model)
        for controls in episodes:
            env.reset(seed=seed)
            mujoco.mj_copyData(data, env.model, env.data)
            for ctrl in controls:
                t0 = {c: f() for c, f in clocks.items()}
                data.ctrl[:] = ctrl
                for _ in range(env.substeps):
                    mujoco.mj_step(env.model, data)
                for c, f in clocks.items():
                    row[f"replay_{c}"] += f() - t0[c]
        env.reset(seed=seed)
        mujoco.mj_copyData(data, env.model, env.data)
        t0 = {c: f() for c, f in clocks.items()}
        for _ in range(steps * env.substeps):
            mujoco.mj_step(env.model, data)
        for c, f in clocks.items():
            row[f"still_{c}"] += f() - t0[c]
        rows.append(row)

    def median(key: str) -> float:
        return float(np.median([row[key] for row in rows]))

    def median_ratio(num: str, den: str) -> float:
        return float(np.median([row[num] / row[den] for row in rows]))

    result = {"steps": steps, "reps": reps, "substeps": env.substeps}
    for c in clocks:
        result[c] = {
            "env_step_us": 1e6 * median(f"step_{c}") / steps,
            "replay_mj_step_x5_us": 1e6 * median(f"replay_{c}") / steps,
            "still_mj_step_x5_us": 1e6 * median(f"still_{c}") / steps,
            "replay_over_env_step": median_ratio(f"replay_{c}", f"step_{c}"),
            "still_over_env_step": median_ratio(f"still_{c}", f"step_{c}"),
            "env_step_no_ik_us": 1e6 * median(f"step_no_ik_{c}") / steps,
            "replay_over_env_step_no_ik": median_ratio(f"replay_{c}", f"step_no_ik_{c}"),
            "still_over_env_step_no_ik": median_ratio(f"still_{c}", f"step_no_ik_{c}"),
            "expert_act_us": 1e6 * median(f"act_{c}") / steps,
            "expert_act_over_replay": median_ratio(f"act_{c}", f"replay_{c}"),
        }
    result["env_steps_per_s"] = steps / median("step_wall")
    result["real_time_factor"] = steps / FPS / median("step_wall")
    return result, ik_calls


# ---------------------------------------------------------------------------------------- IK
def plate_poses(kin: Kinematics, home_q: np.ndarray) -> tuple[list, np.ndarray]:
    """Tip targets over the plate (5 x 5 grid, 3 heights, 3 orientations) and their joints."""
    plate = plate_of("cube")
    targets, qs = [], []
    for cell in range(GRID_CELLS):
        x, y = plate.grid_xy(cell)
        for z in (0.01, 0.05, 0.10):
            for yaw_offset, pitch, roll in ((-0.25, 0.55, 0.05), (0.0, 0.65, 0.15), (0.25, 0.75, 0.25)):
                quat = orientation_quat(np.arctan2(y, x) + yaw_offset, pitch, roll)
                position = np.array([x, y, plate.top + z])
                q, _ = kin.solve_ik(position, quat, home_q, max_iters=100)
                targets.append((position, quat))
                qs.append(q)
    return targets, np.array(qs)


def percentiles_us(times: list[float]) -> dict:
    t = 1e6 * np.asarray(times)
    return {"p50_us": float(np.percentile(t, 50)), "p99_us": float(np.percentile(t, 99)), "n": len(t)}


def bench_ik(ik_calls: list[tuple], home_q: np.ndarray) -> dict:
    kin = Kinematics(model_error=1.0, seed=0)
    control_times, control_residuals = [], []
    for position, quat, q_init in ik_calls:
        t0 = time.perf_counter()
        _, residual = kin.solve_ik(position, quat, q_init)
        control_times.append(time.perf_counter() - t0)
        control_residuals.append(residual)
    targets, _ = plate_poses(Kinematics(), home_q)
    cold_times, cold_residuals = [], []
    for position, quat in targets:
        t0 = time.perf_counter()
        _, residual = kin.solve_ik(position, quat, home_q, max_iters=100)
        cold_times.append(time.perf_counter() - t0)
        cold_residuals.append(residual)
    return {
        "control": {**percentiles_us(control_times), "max_residual": float(np.max(control_residuals))},
        "cold": {
            **percentiles_us(cold_times),
            "converged_1e-5": float(np.mean(np.array(cold_residuals) < 1e-5)),
            "max_residual": float(np.max(cold_residuals)),
        },
    }


# ------------------------------------------------------------------------------- model error
def bench_model_error(home_q: np.ndarray, seeds: range) -> dict:
    nominal = Kinematics()
    _, qs = plate_poses(nominal, home_q)
    true_tips = np.array([nominal.tip_pose(q)[:3] for q in qs])
    per_seed = {}
    for seed in seeds:
        believed = Kinematics(model_error=1.0, seed=seed)
        errors_mm = 1e3 * np.linalg.norm(np.array([believed.tip_pose(q)[:3] for q in qs]) - true_tips, axis=1)
        per_seed[seed] = {"mean_mm": float(errors_mm.mean()), "max_mm": float(errors_mm.max())}
    means = [s["mean_mm"] for s in per_seed.values()]
    return {
        "configurations": len(qs),
        "per_seed": per_seed,
        "mean_mm": float(np.mean(means)),
        "max_mm": float(max(s["max_mm"] for s in per_seed.values())),
        "seed_mean_range_mm": [float(min(means)), float(max(means))],
    }


# ---------------------------------------------------------------------------- expert success
_env_cache: dict = {}


def expert_episode(job: tuple[str, int, str, int]) -> dict:
    """One grid episode: (task, cell, style, model_error_seed) -> outcome."""
    task, cell, style, model_error_seed = job
    key = (task, model_error_seed)
    if key not in _env_cache:
        _env_cache[key] = ChopsticksEnv(task=task, placement="grid", model_error_seed=model_error_seed)
    env = _env_cache[key]
    expert = ScriptedExpert(task, seed=cell if style == "seeded" else None)
    obs, info = env.reset(seed=cell)
    steps = 0
    while True:
        obs, _, terminated, truncated, info = env.step(expert.act(obs["agent_pos"]))
        steps += 1
        if terminated or truncated:
            break
    return {
        "task": task,
        "cell": cell,
        "style": style,
        "success": bool(info["is_success"]),
        "physics_error": bool(info["physics_error"]),
        "steps": steps,
    }


def bench_success(styles: list[str], workers: int, model_error_seed: int, cells: int = GRID_CELLS) -> dict:
    jobs = [
        (task, cell, style, model_error_seed) for style in styles for task in TASKS for cell in range(cells)
    ]
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        results = pool.map(expert_episode, jobs, chunksize=5)
    table: dict = {}
    for style in styles:
        for task in TASKS:
            rows = [r for r in results if r["style"] == style and r["task"] == task]
            wins = [r for r in rows if r["success"]]
            table.setdefault(style, {})[task] = {
                "success_rate": len(wins) / len(rows),
                "failed_cells": [r["cell"] for r in rows if not r["success"]],
                "physics_errors": sum(r["physics_error"] for r in rows),
                "mean_steps_success": float(np.mean([r["steps"] for r in wins])) if wins else None,
            }
    return table


# ------------------------------------------------------------------------------------- report
def print_report(report: dict) -> None:
    step = report["step"]
    print(
        f"\n== env.step ({step['steps']} steps of expert episodes, cube, model error on; "
        f"median of {step['reps']} repetitions in this process)"
    )
    print("                                   wall us   cpu us   floor / figure (wall, cpu)")
    for name, key, floor in (
        ("env.step", "env_step_us", None),
        (
            f"  floor: bare mj_step x{step['substeps']}, replayed",
            "replay_mj_step_x5_us",
            "replay_over_env_step",
        ),
        (
            f"  floor: bare mj_step x{step['substeps']}, arm still",
            "still_mj_step_x5_us",
            "still_over_env_step",
        ),
        ("env.step, IK answers handed back", "env_step_no_ik_us", None),
        ("  the replayed floor / it", "replay_mj_step_x5_us", "replay_over_env_step_no_ik"),
        ("  the arm-still floor / it", "still_mj_step_x5_us", "still_over_env_step_no_ik"),
        ("expert.act (target <= 50 us)", "expert_act_us", None),
    ):
        wall, cpu = step["wall"][key], step["cpu"][key]
        ratio = f"   {step['wall'][floor]:.2f}  {step['cpu'][floor]:.2f}" if floor else ""
        print(f"{name:34s} {wall:8.1f} {cpu:8.1f}{ratio}")
    print(
        f"expert.act / replayed floor        {step['wall']['expert_act_over_replay']:8.2f} "
        f"{step['cpu']['expert_act_over_replay']:8.2f}   (machine-independent size of act)"
    )
    print(f"env steps/s {step['env_steps_per_s']:.0f}, real-time factor {step['real_time_factor']:.1f} x")
    ik = report["ik"]
    print("\n== IK solve (DLS, Pinocchio)     p50 us   p99 us      n")
    for name in ("control", "cold"):
        row = ik[name]
        print(f"{name:28s} {row['p50_us']:8.1f} {row['p99_us']:8.1f} {row['n']:6d}")
    print(f"cold solves converged (< 1e-5): {100 * ik['cold']['converged_1e-5']:.1f} %")
    error = report["model_error"]
    print(f"\n== model error: tip position error over the plate ({error['configurations']} poses)")
    print("seed  mean mm  max mm")
    for seed, row in error["per_seed"].items():
        print(f"{seed:>4}  {row['mean_mm']:7.2f}  {row['max_mm']:6.2f}")
    print(f"all   {error['mean_mm']:7.2f}  {error['max_mm']:6.2f}")
    targets = {"cube": 0.96, "ball20": 0.88, "ball14": 0.80}
    print(
        f"\n== scripted expert, {report['cells']}-cell grid, model error on (model_error_seed {report['model_error_seed']})"
    )
    print("style   task     success  target  steps  physics errors  failed cells")
    for style, rows in report["success"].items():
        for task, row in rows.items():
            steps = f"{row['mean_steps_success']:5.0f}" if row["mean_steps_success"] else "    -"
            print(
                f"{style:7s} {task:7s} {100 * row['success_rate']:7.0f} % {100 * targets[task]:5.0f} % "
                f"{steps}  {row['physics_errors']:14d}  {row['failed_cells']}"
            )
    print(
        f"\nwall time {report['wall_s']:.0f} s on {report['machine']['cpus']} CPUs ({report['machine']['cpu']})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=Path("outputs/bench_sim.json"), help="JSON report path")
    parser.add_argument(
        "--steps", type=int, default=1000, help="env steps per repetition of the throughput benchmark"
    )
    parser.add_argument(
        "--reps", type=int, default=5, help="repetitions of the throughput benchmark (medians)"
    )
    parser.add_argument(
        "--cells", type=int, default=GRID_CELLS, help="grid cells of the success table (25: all)"
    )
    parser.add_argument("--workers", type=int, default=2, help="processes for the success table")
    parser.add_argument(
        "--styles",
        nargs="+",
        choices=["mean", "seeded"],
        default=["mean", "seeded"],
        help="expert styles: the mean style (the Expert row) and/or a seeded style per episode (the demos)",
    )
    parser.add_argument("--model-error-seed", type=int, default=0)
    parser.add_argument(
        "--skip-success", action="store_true", help="only the speed, IK and model error parts"
    )
    args = parser.parse_args()

    start = time.perf_counter()
    home_q = ChopsticksEnv()._home_q
    step, ik_calls = bench_step(args.steps, args.reps)
    report = {
        "command": "benchmarks/bench_sim.py " + " ".join(os.sys.argv[1:]),
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
            "load_average_at_start": os.getloadavg(),
            "mujoco": mujoco.__version__,
        },
        "model_error_seed": args.model_error_seed,
        "cells": args.cells,
        "step": step,
        "ik": bench_ik(ik_calls, home_q),
        "model_error": bench_model_error(home_q, range(10)),
        "success": {}
        if args.skip_success
        else bench_success(args.styles, args.workers, args.model_error_seed, args.cells),
    }
    report["wall_s"] = time.perf_counter() - start
    report["machine"]["load_average_at_end"] = os.getloadavg()
    print_report(report)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(report, indent=2))
    tmp.replace(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
