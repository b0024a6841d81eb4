"""What survives a recording killed at a random moment (issue 32, item 7; docs/DATA.md).

Each trial starts a process that records episodes the way ``lerobot-record`` does (LeRobot's
``create`` / ``add_frame`` / ``save_episode``, 11-D state and 8-D action at 100 frames an episode,
no video), with LeRobot's default writer or with ``--robot.episode_files=true``'s
:func:`~lerobot_chopsticks.data.episode_files.close_each_episode`, and sends it SIGKILL after a
uniformly random time, so that kills land while frames are added and while episodes are saved. The
process prints each episode's index once ``save_episode`` returned; the trial then loads the root
with ``LeRobotDataset`` and counts what is readable.

    .venv/bin/python experiments/kill_recording.py --trials 20 --out outputs/kill_recording.json
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RECORDER = """
import sys
from pathlib import Path
import numpy as np
from lerobot.datasets import LeRobotDataset
from lerobot_chopsticks.data.episode_files import close_each_episode

if sys.argv[2] == "episode_files":
    close_each_episode()
FEATURES = {"observation.state": {"dtype": "float32", "shape": (11,), "names": None},
            "action": {"dtype": "float32", "shape": (8,), "names": None}}
dataset = LeRobotDataset.create("local/rec", 100, FEATURES, root=Path(sys.argv[1]), robot_type="chopsticks",
                                use_videos=False)
print("ready", flush=True)
for episode in range(10**6):
    for frame in range(100):
        value = np.float32(episode * 1000 + frame)
        dataset.add_frame({"observation.state": np.full(11, value), "action": np.full(8, value), "task": "pick"})
    dataset.save_episode()
    print(episode, flush=True)
"""


def trial(root: Path, mode: str, delay: float) -> dict:
    """Record into ``root`` until SIGKILL ``delay`` s after the dataset was created; what loads."""
    from lerobot.datasets import LeRobotDataset

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    recorder = subprocess.Popen(
        [sys.executable, "-c", RECORDER, str(root), mode],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=env,
    )
    assert recorder.stdout.readline() == "ready\n"
    time.sleep(delay)
    recorder.send_signal(signal.SIGKILL)
    saved = len(recorder.stdout.read().split())
    recorder.wait()
    try:
        dataset = LeRobotDataset("local/rec", root=root)
        episodes, frames = dataset.meta.total_episodes, len(dataset)
        rows = len(dataset.hf_dataset)
        states = np.stack(dataset.hf_dataset["observation.state"])[:frames, 0] if frames else np.empty(0)
        expected = np.concatenate([e * 1000 + np.arange(100) for e in range(episodes)]) if episodes else []
        # intact: the episodes the metadata counts hold their own frames, in order; data_rows beyond
        # them are an episode whose data file was closed but whose metadata was never written
        intact = bool(np.array_equal(states, expected))
        loaded = {"episodes": episodes, "frames": frames, "data_rows": rows, "intact": intact}
    except Exception as error:  # what a user would see: the kind of failure, in one line
        loaded = {"error": f"{type(error).__name__}: {str(error).splitlines()[0][:160]}"}
    return {"mode": mode, "delay_s": round(delay, 3), "saved": saved, **loaded}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20, help="kills per writer mode")
    parser.add_argument("--max_delay", type=float, default=3.0, help="kill within this many seconds")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("outputs/kill_recording.json"))
    args = parser.parse_args()
    import datasets

    datasets.disable_progress_bars()
    rng = np.random.default_rng(args.seed)
    results = []
    with tempfile.TemporaryDirectory() as work:
        for i in range(args.trials):
            delay = float(rng.uniform(0.2, args.max_delay))
            for mode in ("default", "episode_files"):
                results.append(trial(Path(work) / f"{mode}_{i}", mode, delay))
                print(json.dumps(results[-1]), flush=True)
    summary = {}
    for mode in ("default", "episode_files"):
        mine = [r for r in results if r["mode"] == mode]
        summary[mode] = {
            "trials": len(mine),
            "episodes_saved": sum(r["saved"] for r in mine),
            "episodes_loaded": sum(r.get("episodes", 0) for r in mine if r.get("intact")),
            "roots_that_load_intact": sum(bool(r.get("intact")) for r in mine),
            "roots_that_fail": sum("error" in r for r in mine),
            "kills_with_every_saved_episode": sum(
                r.get("intact", False) and r["episodes"] >= r["saved"] for r in mine
            ),
        }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"summary": summary, "trials": results}, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
