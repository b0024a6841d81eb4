"""Toy jobs for tests/test_reproduce_jobs.py: module-level, so that a worker process or a Ray
task imports them by name, and they write files as the pipeline's stages do."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from lerobot_chopsticks.reproduce.jobs import Job, Stages, run_jobs, worker_pool


def write(path: Path, *inputs: Path) -> dict:
    """``path``: its name, then the inputs' text; the details say how it was run."""
    import torch

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(path.name + "".join(p.read_text() for p in inputs))
    return {"bytes": path.stat().st_size, "torch_threads": torch.get_num_threads()}


def toy_jobs(out: Path) -> list[Job]:
    """Four jobs, the first listed waiting on the next two, the last on the first."""
    return [
        Job("c", write, (out / "c.txt", out / "a" / "a.txt", out / "b.txt"), (out / "c.txt",), ("a", "b")),
        Job("a", write, (out / "a" / "a.txt",), (out / "a",)),
        Job("b", write, (out / "b.txt",)),
        Job("d", write, (out / "d" / "d.txt", out / "c.txt"), (out / "d",), ("c",)),
    ]


def started(out: Path, name: str, seconds: float) -> None:
    """Leave ``out/started/<name>`` (this worker's pid) and sleep ``seconds``."""
    (out / "started").mkdir(parents=True, exist_ok=True)
    (out / "started" / name).write_text(str(os.getpid()))
    time.sleep(seconds)


def fail_once_running(path: Path) -> None:
    """Raise once ``path`` exists: another job is running."""
    while not path.exists():
        time.sleep(0.05)
    raise RuntimeError("toy failure")


@dataclass
class SlowConfig:
    output_dir: Path
    jobs: int = 6
    seconds: float = 30.0


def run(cfg: SlowConfig) -> int:
    """A quick job, then ``jobs`` slow ones on two workers: a command to interrupt."""
    out = cfg.output_dir
    slow = [
        Job(f"slow:{i}", started, (out, f"slow_{i}", cfg.seconds), after=("quick",)) for i in range(cfg.jobs)
    ]
    with worker_pool(2) as pool:
        run_jobs(pool, Stages(out), [Job("quick", started, (out, "quick", 0)), *slow], "slow")
    return 0
