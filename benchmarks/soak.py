"""Soak benchmark (issue #16): does memory stay flat over long runs, and what does a run warn?

    MUJOCO_GL=egl .venv/bin/python benchmarks/soak.py --out outputs/soak.json   # 1000 episodes, 100k steps
    MUJOCO_GL=egl .venv/bin/python benchmarks/soak.py --tiny                    # seconds, for the test

Two phases in one process:
- ``episodes``: scripted-expert episodes through the env, as ``collect`` runs them
  (``collect._episode``: reset, expert, step to the end; the trajectory is built and dropped);
- ``record``: control steps of the sim robot under ``lerobot-record``'s own ``record_loop``, the
  teleoperator ``chopsticks_pose_stream`` reading a file of poses (a slow circle around the start
  pose), into a LeRobotDataset saved every ``--episode-steps`` steps. LeRobot's sleep between
  steps is skipped (``precise_sleep`` replaced by a no-op), so the loop runs at simulation speed.

For each phase it reports the resident memory (VmRSS) at the start, after a warm-up (the first
10% of the work: caches, allocator pools, the first dataset files), at the end, and the largest
value sampled; and every warning (Python ``warnings`` and log records of level WARNING or
higher, counted by their first 100 characters with numbers as ``#``). "Flat" means: from the warm-up to the end, the
resident memory grows by at most ``FLAT_MB`` (20 MB); a leak of 200 bytes per step would add
20 MB over 100 000 steps.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import platform
import re
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

FLAT_MB = 20.0
WARM_UP = 0.1  # share of a phase's work done before the reference measurement


def rss_mb() -> float:
    """Resident memory of this process now (Linux ``/proc``), in MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


class Memory:
    """RSS at the start, after the warm-up, at the end, and the peak of the samples taken."""

    def __init__(self, total: int):
        self.warm_up_at = max(1, math.ceil(WARM_UP * total))
        self.start = self.peak = rss_mb()
        self.warm = None

    def sample(self, done: int) -> None:
        now = rss_mb()
        self.peak = max(self.peak, now)
        if done == self.warm_up_at:
            self.warm = now

    def report(self) -> dict:
        end = rss_mb()
        growth = end - self.warm
        return {
            "rss_start_mb": round(self.start, 1),
            "rss_after_warm_up_mb": round(self.warm, 1),
            "rss_end_mb": round(end, 1),
            "rss_peak_mb": round(max(self.peak, end), 1),
            "growth_after_warm_up_mb": round(growth, 1),
            "flat": growth <= FLAT_MB,
        }


def warning_key(kind: str, message: str) -> str:
    """One key per kind of warning: "running slower (79.3 Hz)" and "(60.0 Hz)" count together."""
    return f"{kind} {re.sub(r'[0-9]+(\.[0-9]+)?', '#', message)[:100]}"


class WarningCounter(logging.Handler):
    def __init__(self):
        super().__init__(level=logging.WARNING)
        self.counts: Counter = Counter()

    def emit(self, record: logging.LogRecord) -> None:
        self.counts[warning_key(record.levelname, record.getMessage())] += 1


def soak_episodes(episodes: int) -> dict:
    from lerobot_chopsticks.data.collect import _episode
    from lerobot_chopsticks.sim.env import ChopsticksEnv
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    env = ChopsticksEnv(task="ball14", placement="random")
    expert = ScriptedExpert(env.task)
    memory = Memory(episodes)
    outcomes: Counter = Counter()
    frames = 0
    start = time.perf_counter()
    for seed in range(episodes):
        result = _episode(env, expert, False, seed)
        outcomes[result.outcome] += 1
        frames += len(result.trajectory) if result.trajectory is not None else 0
        memory.sample(seed + 1)
    env.close()
    return {
        "episodes": episodes,
        "outcomes": dict(outcomes),
        "kept_frames": frames,
        "seconds": round(time.perf_counter() - start, 1),
        **memory.report(),
    }


def pose_file(path: Path, start: np.ndarray, steps: int) -> None:
    """A tracker log: the tips circle 2 cm around ``start`` every 5 s, opening and closing."""
    from lerobot_chopsticks.layout import OPENING
    from lerobot_chopsticks.teleoperators.pose_stream.protocol import encode_message

    with path.open("wb") as f:
        for i in range(steps):
            phase = 2 * math.pi * i / 500
            pose = start.copy()
            pose[:3] += [0.02 * math.sin(phase), 0.02 * (1 - math.cos(phase)), 0.01 * math.sin(phase)]
            pose[OPENING] = start[OPENING] + 0.05 * math.sin(phase)
            f.write(encode_message(pose, seq=i) + b"\n")


def soak_record(steps: int, episode_steps: int, workdir: Path) -> dict:
    from lerobot.datasets import LeRobotDataset
    from lerobot.processor import make_default_processors
    from lerobot.scripts import lerobot_record
    from lerobot.teleoperators import make_teleoperator_from_config

    from lerobot_chopsticks.data.features import ROBOT_TYPE, dataset_features
    from lerobot_chopsticks.layout import ACTION_NAMES, FPS
    from lerobot_chopsticks.robots.chopsticks.chopsticks import ChopsticksRobot
    from lerobot_chopsticks.robots.chopsticks.config_chopsticks import ChopsticksRobotConfig
    from lerobot_chopsticks.teleoperators.pose_stream.config_pose_stream import PoseStreamTeleopConfig

    calibration = workdir / "calibration"
    robot = ChopsticksRobot(ChopsticksRobotConfig(seed=0, calibration_dir=calibration))
    robot.connect()
    obs = robot.get_observation()
    poses = workdir / "poses.jsonl"
    pose_file(poses, np.array([obs[name] for name in ACTION_NAMES]), steps)
    teleop = make_teleoperator_from_config(
        PoseStreamTeleopConfig(source="file", path=poses, calibration_dir=calibration)
    )
    teleop.connect()
    dataset = LeRobotDataset.create(
        "local/soak",
        FPS,
        dataset_features(),
        root=workdir / "dataset",
        robot_type=ROBOT_TYPE,
        use_videos=False,
    )
    teleop_processor, robot_processor, observation_processor = make_default_processors()
    episodes = steps // episode_steps
    memory = Memory(episodes)
    precise_sleep, lerobot_record.precise_sleep = lerobot_record.precise_sleep, lambda seconds: None
    events = {"exit_early": False}
    send, sent = robot.send_action, 0

    def send_action(action):
        """The robot's, ending the episode after ``episode_steps`` (record_loop checks before a step)."""
        nonlocal sent
        sent += 1
        events["exit_early"] = sent % episode_steps == 0
        return send(action)

    robot.send_action = send_action
    start = time.perf_counter()
    try:
        for episode in range(episodes):
            lerobot_record.record_loop(
                robot,
                events,
                FPS,
                teleop_processor,
                robot_processor,
                observation_processor,
                dataset=dataset,
                teleop=teleop,
                control_time_s=10**9,
                single_task="soak",
            )
            dataset.save_episode()
            memory.sample(episode + 1)
    finally:
        lerobot_record.precise_sleep = precise_sleep
    seconds = time.perf_counter() - start
    dataset.finalize()
    teleop.disconnect()
    robot.disconnect()
    return {
        "steps": dataset.meta.total_frames,
        "episodes": dataset.meta.total_episodes,
        "rejected_messages": teleop.rejected,
        "seconds": round(seconds, 1),
        **memory.report(),
    }


def run(episodes: int, steps: int, episode_steps: int) -> dict:
    counter = WarningCounter()
    logging.getLogger().addHandler(counter)
    with warnings.catch_warnings(record=True) as caught, tempfile.TemporaryDirectory() as tmp:
        warnings.simplefilter("always")
        results = {
            "platform": platform.platform(),
            "flat_mb": FLAT_MB,
            "episodes": soak_episodes(episodes),
            "record": soak_record(steps, episode_steps, Path(tmp)),
        }
    logging.getLogger().removeHandler(counter)
    counter.counts.update(warning_key(w.category.__name__, str(w.message)) for w in caught)
    results["warnings"] = dict(counter.counts)
    return results


def main() -> None:
    import datasets

    datasets.disable_progress_bars()  # one per saved episode
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000, help="expert episodes through the env")
    parser.add_argument("--steps", type=int, default=100_000, help="control steps under record_loop")
    parser.add_argument("--episode-steps", type=int, default=1000, help="steps per recorded episode")
    parser.add_argument("--tiny", action="store_true", help="3 episodes, 300 steps: a quick check")
    parser.add_argument("--out", type=Path, help="write the results as JSON here")
    args = parser.parse_args()
    if args.tiny:
        args.episodes, args.steps, args.episode_steps = 3, 300, 100
    results = run(args.episodes, args.steps, args.episode_steps)
    print(json.dumps(results, indent=2))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
