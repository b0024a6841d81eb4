"""Many environments at once (issue #15): env steps/s of LeRobot's vector envs and of the collector.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_vec.py --out outputs/bench_vec.json

Measures, in one run on one machine:
- LeRobot's ``make_env`` for ``--env.type=chopsticks`` (what ``lerobot-eval`` builds:
  ``SyncVectorEnv``, or ``AsyncVectorEnv`` with forkserver workers, ``--eval.use_async_envs``)
  with N envs, stepped with the scripted expert's actions (one expert per env, in the main
  process, as a policy would be): env steps/s while stepping, beside the floor of one bare
  ``ChopsticksEnv`` stepped in the same loop (ratio: vector / bare), and the CPU time per env
  step of the main process and its workers together; the start-up (building the vector env
  and its first reset), wall and CPU;
- with ``--render``, the same while rendering what ``lerobot-eval``'s video callback renders
  after every step (``render_frame``: the first 10 envs of a sync vector env, every env of an
  async one, via ``env.call("render")``);
- ``collect_dataset`` (``lerobot-chopsticks collect``) with W workers: frames written per
  second of the whole collection, start-up and writing included (wall only: the pool's
  workers are gone before their CPU time can be read).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

# Imported here, as lerobot-eval's script does: the async env's forkserver preloads __main__, so
# its workers start with LeRobot imported, as lerobot-eval's do.
import lerobot.scripts.lerobot_eval  # noqa: F401
import numpy as np

VIDEO_EPISODES = 10  # lerobot_eval's max_episodes_rendered


def _tree_cpu() -> float:
    """CPU seconds of this process and its live descendants (the async env's workers)."""
    import psutil

    total = 0.0
    for proc in (psutil.Process(), *psutil.Process().children(recursive=True)):
        try:
            times = proc.cpu_times()
        except psutil.NoSuchProcess:
            continue
        total += times.user + times.system
    return total


def bench_bare(steps: int) -> dict:
    """One ``ChopsticksEnv`` (the EnvConfig's settings) stepped by the expert: the floor per env step."""
    from lerobot_chopsticks.envs import ChopsticksEnvConfig
    from lerobot_chopsticks.sim.env import ChopsticksEnv
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    env = ChopsticksEnv(**ChopsticksEnvConfig(task="cube").gym_kwargs)
    expert = ScriptedExpert("cube", seed=None)
    obs, _ = env.reset(seed=0)
    t0, cpu0 = time.perf_counter(), time.process_time()
    for step in range(steps):
        obs, _, terminated, truncated, _ = env.step(expert.act(obs["agent_pos"]))
        if terminated or truncated:
            expert.reset(None)
            obs, _ = env.reset(seed=step)
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    env.close()
    return {"steps": steps, "wall_s": wall, "steps_per_s": steps / wall, "cpu_us_per_step": cpu / steps * 1e6}


def bench_vector(n_envs: int, use_async: bool, steps: int, render: bool) -> dict:
    """``steps`` steps of LeRobot's vector env of ``n_envs`` chopsticks envs, as lerobot-eval makes it."""
    import gymnasium as gym
    from lerobot.envs import make_env

    from lerobot_chopsticks.envs import ChopsticksEnvConfig
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    cpu0, t0 = _tree_cpu(), time.perf_counter()
    envs = make_env(ChopsticksEnvConfig(task="cube"), n_envs=n_envs, use_async_envs=use_async)
    env = envs["chopsticks"][0]
    experts = [ScriptedExpert("cube", seed=None) for _ in range(n_envs)]
    obs, _ = env.reset(seed=list(range(n_envs)))
    startup, cpu1 = time.perf_counter() - t0, _tree_cpu()
    frames = 0

    def render_frame() -> None:  # lerobot_eval.eval_policy's render_frame
        nonlocal frames
        n = min(VIDEO_EPISODES, n_envs)
        if isinstance(env, gym.vector.SyncVectorEnv):
            frames += len(np.stack([env.envs[i].render() for i in range(n)]))
        else:
            frames += len(np.stack(env.call("render")[:n]))

    t1 = time.perf_counter()
    for _ in range(steps):
        actions = np.stack(
            [expert.act(state) for expert, state in zip(experts, obs["agent_pos"], strict=True)]
        )
        obs, _, terminated, truncated, _ = env.step(actions)
        if render:
            render_frame()
        for i in np.flatnonzero(terminated | truncated):
            experts[i].reset(None)
    wall, cpu2 = time.perf_counter() - t1, _tree_cpu()
    env.close()
    return {
        "n_envs": n_envs,
        "vector_env": type(env).__name__,
        "render": render,
        "vector_steps": steps,
        "startup_s": startup,
        "startup_cpu_s": cpu1 - cpu0,
        "wall_s": wall,
        "steps_per_s": n_envs * steps / wall,
        "cpu_us_per_step": (cpu2 - cpu1) / (n_envs * steps) * 1e6,
        "frames_rendered": frames,
    }


def bench_collect(workers: int, episodes: int) -> dict:
    """``collect_dataset`` of ``episodes`` cube demonstrations with ``workers`` processes."""
    from lerobot_chopsticks.data.collect import CollectEnvConfig, collect_dataset

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = collect_dataset(
            CollectEnvConfig(task="cube"), episodes, Path(tmp) / "d", "local/bench", workers, progress=False
        )
        wall = time.perf_counter() - t0
    frames = result.summary.total_frames
    return {
        "workers": workers,
        "episodes": episodes,
        "attempts": result.attempts,
        "frames": frames,
        "wall_s": wall,
        "frames_per_s": frames / wall,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 8, 25], help="vector env sizes N")
    parser.add_argument("--steps", type=int, default=200, help="vector steps per measurement")
    parser.add_argument(
        "--render", action="store_true", help="also measure with lerobot-eval's video rendering"
    )
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2, 8, 25], help="collector workers W")
    parser.add_argument("--episodes", type=int, default=25, help="collector episodes per measurement")
    parser.add_argument("--out", type=Path, default=Path("outputs/bench_vec.json"))
    args = parser.parse_args()

    found = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load": os.getloadavg()},
        "bare": bench_bare(args.steps),
    }
    bare = found["bare"]["steps_per_s"]
    print(
        f"bare ChopsticksEnv: {bare:.0f} steps/s (floor), {found['bare']['cpu_us_per_step']:.0f} CPU us/step"
    )
    found["vector"] = []
    for n_envs in args.envs:
        for use_async in (False, True):
            for render in (False, True) if args.render else (False,):
                row = bench_vector(n_envs, use_async, args.steps, render)
                row["over_bare"] = row["steps_per_s"] / bare
                found["vector"].append(row)
                print(
                    f"N={n_envs:3d} {row['vector_env']:15s} render={render!s:5s}: {row['steps_per_s']:6.0f} "
                    f"steps/s ({row['over_bare']:.2f} of bare), {row['cpu_us_per_step']:.0f} CPU us/step, "
                    f"start-up {row['startup_s']:.1f} s ({row['startup_cpu_s']:.1f} CPU s)"
                )
    found["collect"] = []
    for workers in args.workers:
        row = bench_collect(workers, args.episodes)
        row["over_bare"] = row["frames_per_s"] / bare
        found["collect"].append(row)
        print(
            f"collect W={workers:3d}: {row['frames_per_s']:6.0f} frames/s ({row['over_bare']:.2f} of bare), "
            f"{row['wall_s']:.1f} s for {row['frames']} frames"
        )
    found["machine"]["load_end"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(found, indent=2))


if __name__ == "__main__":
    main()
