"""Resumable stages and the worker processes that run them, for ``reproduce`` and ``dagger``.

A finished stage leaves ``DIR/stages/<name>.json`` (its seconds and details) and is skipped when
the command runs again; an unfinished one has its outputs cleared and is redone from scratch.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path


def _clear(paths: Iterable[Path]) -> None:
    for path in paths:
        shutil.rmtree(path, ignore_errors=True)


class Stages:
    """Runs named stages once: a finished stage's record in ``DIR/stages`` makes it a no-op."""

    def __init__(self, out: Path):
        self.dir = out / "stages"
        self.dir.mkdir(parents=True, exist_ok=True)

    def record(self, name: str) -> Path:
        return self.dir / f"{name.replace(':', '__')}.json"

    def done(self, name: str) -> bool:
        return self.record(name).is_file()

    def finish(self, name: str, seconds: float, **details) -> None:
        tmp = self.record(name).with_suffix(".tmp")
        tmp.write_text(json.dumps({"stage": name, "seconds": round(seconds, 1), **details}, indent=2))
        tmp.replace(self.record(name))

    def run(
        self,
        name: str,
        fn: Callable[[], dict | None],
        outputs: Iterable[Path] = (),
        inputs: dict | None = None,
    ) -> bool:
        """Run ``fn`` in this process unless ``name`` is done; its ``outputs`` are cleared first.
        ``inputs`` (JSON) are kept in the record: a stage done from other inputs is run again.
        True if it ran."""
        if self.done(name) and json.loads(self.record(name).read_text()).get("inputs") == inputs:
            return False
        _clear(outputs)
        start = time.perf_counter()
        details = fn() or {}
        self.finish(name, time.perf_counter() - start, **details, **({"inputs": inputs} if inputs else {}))
        return True


@dataclass(frozen=True)
class Job:
    """A stage run in a worker process: ``fn(*args)``, its ``outputs`` cleared before it starts,
    once the stages named in ``after`` are done."""

    name: str
    fn: Callable[..., dict | None]
    args: tuple = ()
    outputs: tuple[Path, ...] = ()
    after: tuple[str, ...] = ()


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)  # one process per core; the networks are tiny
    if sys.platform == "linux":  # die with the pipeline rather than run its queue on as an orphan
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6").prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


@contextmanager
def worker_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """``workers`` fresh (spawned) single-threaded processes; on leaving, queued jobs are dropped
    (after a failure, start no queued job)."""
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker)
    try:
        yield pool
    finally:
        pool.shutdown(cancel_futures=True)


def _timed(fn: Callable, *args) -> tuple[float, dict | None]:
    """``fn(*args)`` and the seconds it ran, measured in the worker: not the time queued."""
    start = time.perf_counter()
    result = fn(*args)
    return time.perf_counter() - start, result


def run_jobs(pool: ProcessPoolExecutor, stages: Stages, jobs: list[Job], desc: str) -> None:
    """Run the ``jobs`` not done yet on ``pool``, with a progress bar.

    A job is queued as soon as its ``after`` stages are done, those ready together in list order:
    one pool runs stages that depend on each other without idling at a barrier between them. A
    job's record is written here, once its result is back: a job that dies leaves none.
    """
    from tqdm import tqdm

    waiting = [job for job in jobs if not stages.done(job.name)]
    running: dict[Future, str] = {}
    with tqdm(
        total=len(jobs), initial=len(jobs) - len(waiting), desc=desc, unit="job", file=sys.stdout
    ) as bar:
        while waiting or running:
            ready = [job for job in waiting if all(stages.done(name) for name in job.after)]
            for job in ready:
                waiting.remove(job)
                _clear(job.outputs)
                running[pool.submit(_timed, job.fn, *job.args)] = job.name
            if not running:
                raise RuntimeError(f"jobs wait on stages that never finish: {[job.name for job in waiting]}")
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                name = running.pop(future)
                seconds, result = future.result()
                stages.finish(name, seconds, **(result or {}))
                bar.set_postfix_str(name)
                bar.update(1)


@contextmanager
def output_to(log: Path):
    """Send this process's stdout and stderr (file descriptors included) to ``log``."""
    log.parent.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with log.open("w") as f:
        os.dup2(f.fileno(), 1)
        os.dup2(f.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
