"""Benchmark of demonstration collection and conversion (issue #4).

    .venv/bin/python benchmarks/bench_data.py --episodes 20 --files 60 --out outputs/bench_data.json
    .venv/bin/python benchmarks/bench_data.py --paper-scale   # the 1500-demo target, ~10 min

Measures, in one run on one machine:
- collection throughput (kept episodes/s, frames/s) of ``lerobot-chopsticks collect`` with 1 and
  2 workers, after a warm-up that starts the worker server; and the projected time of the
  paper-scale collection (500 successful demos x 3 objects) at the 2-worker rate;
- conversion frames/s of ``lerobot-chopsticks convert`` on synthetic 600-frame ``.npz`` files,
  against writing the same arrays to one parquet file directly with pyarrow (a ratio), and
  against LeRobot's plain recording path (create / add_frame / save_episode / finalize) with no
  file reading or validation, which shows the cost of LeRobot's per-row image embedding that
  the writer skips for image-free tables;
- CPU seconds per kept episode of the simulation (expert + env, one process) and of writing it
  (LeRobot API, main process), measured with ``time.process_time`` so that other load on a
  shared machine does not inflate them, and the paper-scale wall time they imply on 2 idle
  cores (2 workers + the writer sharing them);
- with ``--paper-scale``: the wall time of collecting 500 successful demos of each object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from lerobot_chopsticks.cli import main
from lerobot_chopsticks.data.features import dataset_features
from lerobot_chopsticks.data.raw import read_raw, write_raw
from lerobot_chopsticks.data.synthetic import synthetic_trajectory
from lerobot_chopsticks.data.writer import task_string
from lerobot_chopsticks.layout import FPS, OBJECT
from lerobot_chopsticks.objects import OBJECTS

PAPER_DEMOS = 500


def _collect(root: Path, task: str, episodes: int, workers: int) -> dict:
    start = time.perf_counter()
    args = ["collect", f"--env.task={task}", f"--episodes={episodes}", f"--workers={workers}"]
    code = main([*args, f"--dataset.root={root}", f"--dataset.repo_id=bench/{task}", "--progress=false"])
    seconds = time.perf_counter() - start
    if code != 0:
        raise RuntimeError(f"collect exited with {code}")
    info = json.loads((root / "meta" / "info.json").read_text())
    episodes, frames = info["total_episodes"], info["total_frames"]
    return {
        "task": task,
        "workers": workers,
        "episodes": episodes,
        "frames": frames,
        "seconds": seconds,
        "episodes_per_s": episodes / seconds,
        "frames_per_s": frames / seconds,
    }


def bench_collect(work: Path, episodes: int) -> dict:
    _collect(work / "warmup", "ball14", 1, 2)  # starts the worker server (imports) once
    runs = [_collect(work / f"collect_{w}", "ball14", episodes, w) for w in (1, 2)]
    two = runs[1]
    return {
        "runs": runs,
        "speedup_2_vs_1": two["episodes_per_s"] / runs[0]["episodes_per_s"],
        "projected_paper_scale_s": len(OBJECTS) * PAPER_DEMOS / two["episodes_per_s"],
    }


def bench_cpu(work: Path, episodes: int) -> dict:
    from lerobot_chopsticks.data import collect
    from lerobot_chopsticks.data.writer import write_dataset
    from lerobot_chopsticks.envs import ChopsticksEnvConfig

    collect._init_worker(ChopsticksEnvConfig(task="ball14", placement="random").gym_kwargs, False)
    kept, seed = [], 0
    start = time.process_time()
    while len(kept) < episodes:
        result = collect.run_episode(seed)
        seed += 1
        if result.trajectory is not None:
            kept.append(result.trajectory)
    sim_cpu = (time.process_time() - start) / len(kept)
    start = time.process_time()
    write_dataset(kept, work / "cpu_write", "bench/cpu", "ball14")
    write_cpu = (time.process_time() - start) / len(kept)
    frames = sum(len(t) for t in kept) / len(kept)
    return {
        "episodes": len(kept),
        "attempts": seed,
        "frames_per_episode": frames,
        "sim_cpu_s_per_kept_episode": sim_cpu,
        "write_cpu_s_per_episode": write_cpu,
        "projected_paper_scale_s_on_2_idle_cores": len(OBJECTS) * PAPER_DEMOS * (sim_cpu + write_cpu) / 2,
    }


def bench_convert(work: Path, files: int, length: int) -> dict:
    src = work / "raw"
    src.mkdir()
    for seed in range(files):
        write_raw(synthetic_trajectory(seed, length=length), src / f"demo_{seed:04d}.npz", FPS)
    frames = files * length

    start = time.perf_counter()
    dataset = [f"--dataset.root={work / 'converted'}", "--dataset.repo_id=bench/convert"]
    assert main(["convert", f"--src={src}", *dataset]) == 0
    convert_s = time.perf_counter() - start

    # The same arrays straight to one parquet file with pyarrow: the floor of any writer.
    start = time.perf_counter()
    trajs = [read_raw(p) for p in sorted(src.glob("*.npz"))]
    states = np.concatenate([t.states for t in trajs]).astype(np.float32)
    actions = np.concatenate([t.actions for t in trajs]).astype(np.float32)
    table = pa.table(
        {
            "observation.state": pa.FixedSizeListArray.from_arrays(states.ravel(), states.shape[1]),
            "action": pa.FixedSizeListArray.from_arrays(actions.ravel(), actions.shape[1]),
            "episode_index": np.repeat(np.arange(files), length),
            "frame_index": np.tile(np.arange(length), files),
        }
    )
    pq.write_table(table, work / "direct.parquet")
    direct_s = time.perf_counter() - start

    # LeRobot's plain recording path on the same (already read) arrays, image embedding included.
    from lerobot.datasets import LeRobotDataset

    start = time.perf_counter()
    plain = LeRobotDataset.create(
        "bench/plain", FPS, dataset_features(), root=work / "plain", robot_type="chopsticks", use_videos=False
    )
    task = task_string("ball14")
    for traj in trajs:
        for state, action in zip(
            traj.states.astype(np.float32), traj.actions.astype(np.float32), strict=True
        ):
            plain.add_frame(
                {
                    "observation.state": state,
                    "observation.environment_state": state[OBJECT],
                    "action": action,
                    "task": task,
                }
            )
        plain.save_episode()
    plain.finalize()
    plain_s = time.perf_counter() - start
    return {
        "files": files,
        "frames": frames,
        "convert_frames_per_s": frames / convert_s,
        "pyarrow_direct_frames_per_s": frames / direct_s,
        "lerobot_plain_write_frames_per_s": frames / plain_s,
        "convert_vs_pyarrow_ratio": (frames / convert_s) / (frames / direct_s),
    }


def bench_paper_scale(work: Path) -> dict:
    start = time.perf_counter()
    runs = [_collect(work / f"paper_{task}", task, PAPER_DEMOS, 2) for task in OBJECTS]
    return {"runs": runs, "total_s": time.perf_counter() - start, "target_s": 600}


def main_bench() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="kept episodes per collection run")
    parser.add_argument("--files", type=int, default=60, help="raw files to convert")
    parser.add_argument("--length", type=int, default=600, help="frames per raw file")
    parser.add_argument(
        "--paper-scale", action="store_true", help="also collect 3 x 500 demos with 2 workers"
    )
    parser.add_argument("--out", type=Path, help="write the results as JSON here")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    work = Path(tempfile.mkdtemp(prefix="bench_data_"))
    try:
        results = {
            "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "load": os.getloadavg()},
            "collect": bench_collect(work, args.episodes),
            "cpu": bench_cpu(work, args.episodes),
            "convert": bench_convert(work, args.files, args.length),
        }
        if args.paper_scale:
            results["paper_scale"] = bench_paper_scale(work)
        results["machine"]["load_after"] = os.getloadavg()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(json.dumps(results, indent=2))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main_bench()
