"""Resumable stages and the worker processes that run them, for ``reproduce`` and ``dagger``.

A finished stage leaves ``DIR/stages/<name>.json`` (its seconds and details) and is skipped when
the command runs again; an unfinished one has its outputs cleared and is redone from scratch.

The jobs run on a local pool of worker processes or, with Ray installed, as Ray tasks on a
cluster (:func:`executor`); :func:`run_jobs` takes either.

Ctrl-C (SIGINT to the process group, as a terminal sends it) ends the local workers at once,
silently, with the jobs they were running; the main process hands out no more work, kills any
worker still alive (SIGINT to it alone does the same) and raises ``KeyboardInterrupt``, which the
command reports in one line (exit status 130). On Ray, the unfinished tasks are cancelled, the
running ones killed. The interrupted jobs leave no record: the next run redoes them from scratch.
A failed job stops the others the same way: their results would go unrecorded.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import signal
import socket
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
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


def _init_local_worker() -> None:
    # Ctrl-C from here on ends the worker at once, with no traceback; one pressed while it started
    # (importing the package, seconds) was held back (_Pool.submit) and ends it now.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    if sys.platform == "linux":  # die with the pipeline rather than run its queue on as an orphan
        import ctypes

        ctypes.CDLL("libc.so.6").prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    _init_worker()


class _Pool(ProcessPoolExecutor):
    def submit(self, fn: Callable, /, *args, **kwargs) -> Future:
        """The pool starts its workers here, on demand: they inherit SIGINT blocked, until their
        initializer; this process takes a Ctrl-C pressed meanwhile as soon as it returns."""
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            return super().submit(fn, *args, **kwargs)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)


@contextmanager
def worker_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """``workers`` fresh (spawned) single-threaded processes; on leaving, queued jobs are dropped,
    and after a failure or Ctrl-C the running ones are killed: their results would go unrecorded."""
    context = multiprocessing.get_context("spawn")
    pool = _Pool(workers, mp_context=context, initializer=_init_local_worker)
    try:
        yield pool
    except BaseException as error:
        for process in list(pool._processes.values()):  # Python 3.14: pool.kill_workers()
            process.kill()
        if isinstance(error, BrokenProcessPool):
            # A Ctrl-C to the process group ends the workers at once, and on a loaded machine this
            # process can see them die before its own SIGINT is handled: a moment for that
            # KeyboardInterrupt (raised here), so that the run ends as interrupted, not as broken.
            time.sleep(1.0)
        raise
    finally:
        # The workers are done or dead: this returns at once and leaves no queue's semaphore behind.
        pool.shutdown(cancel_futures=True)


class ExecutorError(RuntimeError):
    """An engine that cannot run: its message is one line for the user."""


def _ray_job(fn: Callable, *args):
    _init_worker()
    return fn(*args)


class _RayExecutor(Executor):
    """Each job a Ray task of one CPU, not retried: a retry would start on a dead try's outputs."""

    def __init__(self, ray):
        self._ray = ray
        self._task = ray.remote(num_cpus=1, max_retries=0)(_ray_job)
        self._submitted: dict = {}  # ObjectRef: its Future

    def submit(self, fn: Callable, /, *args) -> Future:
        ref = self._task.remote(fn, *args)
        self._submitted[ref] = ref.future()
        return self._submitted[ref]

    def cancel_unfinished(self) -> None:
        """Queued or running: a killed task leaves no record, as a killed local worker."""
        for ref, future in self._submitted.items():
            if not future.done():
                self._ray.cancel(ref, force=True)


def _check_address(address: str) -> None:
    """A Ray head's ``host:port`` that answers: ``ray.init`` waits on one that does not forever."""
    host, _, port = address.split("://")[-1].rpartition(":")
    if host and port.isdigit():
        try:
            socket.create_connection((host, int(port)), timeout=10).close()
        except OSError as err:
            raise ExecutorError(f"no Ray cluster answers at {address}: {err.strerror or err}") from None


@contextmanager
def executor(kind: str = "local", workers: int = 1, address: str | None = None) -> Iterator[Executor]:
    """Where :func:`run_jobs` runs the jobs: ``"local"``, :func:`worker_pool` of ``workers``
    processes; ``"ray"``, Ray tasks of one CPU each, on the cluster at ``address`` (``host:port``
    of its head, ``"auto"`` for the one ``ray start`` started on this machine), or on a new local
    Ray instance of ``workers`` CPUs when ``address`` is None.

    On a cluster, every node must import this package (and the jobs' functions) and see the jobs'
    paths, absolute, on a shared filesystem (and, with Ray >= 2.61, the cluster's token: ``ray
    get-auth-token --generate`` on the head, the same file or ``RAY_AUTH_TOKEN_PATH`` everywhere);
    a local instance's workers inherit this process's environment (``PYTHONPATH`` included) and
    working directory. On leaving, the jobs not done are
    cancelled and Ray is shut down if this call started it. Raises :class:`ExecutorError`.
    """
    if kind == "local":
        with worker_pool(workers) as pool:
            yield pool
        return
    if kind != "ray":
        raise ExecutorError(f"no job engine {kind!r}: local or ray")
    try:
        import ray
    except ImportError:
        raise ExecutorError("Ray is not installed: pip install 'lerobot_policy_chopsticks[ray]'") from None
    started = not ray.is_initialized()  # else the caller's Ray, for the caller to shut down
    if started:
        if address is not None:
            _check_address(address)
        try:
            ray.init(address=address or "local", **({} if address else {"num_cpus": workers}))
        except (ConnectionError, ValueError) as err:
            where = f"the Ray cluster at {address}" if address else "a local Ray instance"
            raise ExecutorError(f"cannot use {where}: {' '.join(str(err).split())}") from None
    pool = _RayExecutor(ray)
    try:
        yield pool
    finally:
        pool.cancel_unfinished()
        if started:
            ray.shutdown()


def _timed(fn: Callable, *args) -> tuple[float, dict | None]:
    """``fn(*args)`` and the seconds it ran, measured in the worker: not the time queued."""
    start = time.perf_counter()
    result = fn(*args)
    return time.perf_counter() - start, result


def run_jobs(pool: Executor, stages: Stages, jobs: list[Job], desc: str) -> None:
    """Run the ``jobs`` not done yet on ``pool`` (of :func:`executor`), with a progress bar.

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
