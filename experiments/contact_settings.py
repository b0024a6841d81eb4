"""Why the scene's contact settings: grasps of the scripted expert under MuJoCo's defaults instead.

    .venv/bin/python experiments/contact_settings.py --out outputs/contact_settings.json

Each variant replaces some of our contact settings in the compiled model (nothing else changes)
and is measured three ways, on grid cells (default: the 5 of the diagonal, which take ~5 min on
2 shared cores), model error on, mean-style expert:

- task: the expert picks up the object under the variant (success = held 1 s); an episode goes
  on after success until the object has been held ``--hold`` s. The expert is tuned to our
  settings, so this mixes physics and tuning;
- held ball: the expert grasps and lifts under our settings; once the object has been held
  0.2 s the variant takes over and the expert keeps holding: how long it stays held (capped);
- rolling: how far a 14 mm ball set rolling on the plate at 0.2 m/s gets in 2 s (the plate's
  half side is 10 cm).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from pathlib import Path

import mujoco
import numpy as np

from lerobot_chopsticks import layout
from lerobot_chopsticks.sim.env import FPS, ChopsticksEnv
from lerobot_chopsticks.sim.expert import ScriptedExpert

MUJOCO_SOLREF = (0.02, 1.0)
MUJOCO_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
SWITCH_AFTER = 0.2  # s held under our settings before the variant takes over

# name -> (cone, impratio, condim or None to keep ours, MuJoCo's default solref/solimp)
VARIANTS: dict[str, tuple[int, float, int | None, bool]] = {
    "ours (elliptic, impratio 10, condim 4/6, stiff)": (mujoco.mjtCone.mjCONE_ELLIPTIC, 10.0, None, False),
    "pyramidal cone, impratio 1": (mujoco.mjtCone.mjCONE_PYRAMIDAL, 1.0, None, False),
    "elliptic cone, impratio 1": (mujoco.mjtCone.mjCONE_ELLIPTIC, 1.0, None, False),
    "pyramidal cone, impratio 10": (mujoco.mjtCone.mjCONE_PYRAMIDAL, 10.0, None, False),
    "condim 3 (no torsional/rolling friction)": (mujoco.mjtCone.mjCONE_ELLIPTIC, 10.0, 3, False),
    "default solref/solimp": (mujoco.mjtCone.mjCONE_ELLIPTIC, 10.0, None, True),
    "all MuJoCo defaults": (mujoco.mjtCone.mjCONE_PYRAMIDAL, 1.0, 3, True),
}


def apply_variant(model: mujoco.MjModel, name: str) -> None:
    cone, impratio, condim, default_soft = VARIANTS[name]
    model.opt.cone = cone
    model.opt.impratio = impratio
    if condim is not None:
        model.geom_condim[:] = condim
    if default_soft:
        model.geom_solref[:] = MUJOCO_SOLREF
        model.geom_solimp[:] = MUJOCO_SOLIMP


def grid_episode(job: tuple[str, str, int, float]) -> dict:
    """Task and held-ball measurements of one grid cell: (variant, task, cell, hold cap)."""
    variant, task, cell, cap = job
    result = {"variant": variant, "task": task, "cell": cell}
    for part in ("task", "held"):
        env = ChopsticksEnv(task=task, placement="grid")
        if part == "task":
            apply_variant(env.model, variant)
        expert = ScriptedExpert(task, seed=None)
        obs, info = env.reset(seed=cell)
        success, longest, switched_at = False, 0.0, None
        for _ in range(env.episode_length):
            obs, _, _, _, info = env.step(expert.act(obs["agent_pos"]))
            if info["physics_error"]:
                break
            success |= info["is_success"]
            if part == "held" and switched_at is None and info["held_time"] >= SWITCH_AFTER:
                apply_variant(env.model, variant)
                switched_at = info["held_time"]
            held = info["held_time"] - (switched_at or 0.0) if part == "task" or switched_at else 0.0
            longest = max(longest, held)
            if longest >= cap or (switched_at and info["held_time"] == 0.0):
                break
        if part == "task":
            result |= {"success": success, "task_held_s": longest, "physics_error": info["physics_error"]}
        else:
            result |= {"grasped": switched_at is not None, "held_after_switch_s": longest}
    return result


def rolled_distance(variant: str, speed: float = 0.2, seconds: float = 2.0) -> float:
    """Distance (m) a 14 mm ball rolls on the plate, from near one edge towards the other."""
    env = ChopsticksEnv(task="ball14", placement="grid", model_error=0.0, actuation_noise=0.0)
    apply_variant(env.model, variant)
    obs, _ = env.reset(seed=0, options={"object_xy": (0.42, -0.08)})
    dof = env.model.joint("object_free").dofadr[0]
    env.data.qvel[dof] = speed  # along +x ...
    env.data.qvel[dof + 4] = speed / env.object.half_size  # ... rolling without slipping (about +y)
    start, hold = env.object_pos, obs["agent_pos"][layout.POSE]
    for _ in range(round(seconds * FPS)):
        env.step(hold)
    return float(np.linalg.norm(env.object_pos[:2] - start[:2]))


def summarize(results: list[dict], tasks: list[str]) -> dict:
    table = {}
    for variant in VARIANTS:
        row = {}
        for task in tasks:
            rows = [r for r in results if r["variant"] == variant and r["task"] == task]
            grasped = [r for r in rows if r["grasped"]]
            row[task] = {
                "success_rate": float(np.mean([r["success"] for r in rows])),
                "mean_task_hold_s": float(np.mean([r["task_held_s"] for r in rows])),
                "physics_errors": int(sum(r["physics_error"] for r in rows)),
                "grasped_before_switch": len(grasped),
                "mean_held_after_switch_s": float(np.mean([r["held_after_switch_s"] for r in grasped])),
            }
        table[variant] = row | {"ball14_rolled_2s_m": rolled_distance(variant)}
    return table


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=Path("outputs/contact_settings.json"))
    parser.add_argument("--tasks", nargs="+", default=["ball14"], choices=["cube", "ball20", "ball14"])
    parser.add_argument("--cells", type=int, nargs="+", default=[0, 6, 12, 18, 24], help="grid cells")
    parser.add_argument("--hold", type=float, default=3.0, help="cap on the measured hold (s)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    start = time.perf_counter()
    jobs = [(v, t, c, args.hold) for v in VARIANTS for t in args.tasks for c in args.cells]
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        results = pool.map(grid_episode, jobs, chunksize=5)
    table = summarize(results, args.tasks)
    print(f"grid cells {args.cells}, model error on, holds capped at {args.hold} s")
    print(
        f"{'variant':44s} {'task':7s} {'success':>8s} {'task hold':>10s} {'held after switch':>18s}  rolled 2 s"
    )
    for variant, row in table.items():
        for task in args.tasks:
            r = row[task]
            print(
                f"{variant:44s} {task:7s} {100 * r['success_rate']:6.0f} % {r['mean_task_hold_s']:8.2f} s "
                f"{r['mean_held_after_switch_s']:9.2f} s ({r['grasped_before_switch']:2d})"
                f"  {100 * row['ball14_rolled_2s_m']:6.1f} cm"
            )
    wall = time.perf_counter() - start
    print(f"wall time {wall:.0f} s")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    report = {
        "args": {**vars(args), "out": str(args.out)},
        "table": table,
        "episodes": results,
        "wall_s": wall,
    }
    args.out.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
