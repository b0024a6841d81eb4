"""``lerobot-chopsticks collect --env.task=ball14 --dataset.root=DIR --dataset.repo_id=USER/NAME``:
scripted-expert demonstrations from the MuJoCo sim as a LeRobotDataset (one dataset per object).

Worker processes run whole episodes at simulation speed (seed ``s`` -> ``env.reset(seed=s)``,
``expert.reset(s)``); the main process takes their results in seed order, keeps the first
``--episodes`` successful ones and writes them while the workers go on, so 1 and 2 workers
give the same dataset. Dropped episodes are counted by reason (timeout, physics_error,
failed, error, invalid).

``--dart_noise=[POS_M,OPENING_RAD]`` collects DART demonstrations (Laskey et al. 2017): the env
executes the expert's action plus zero-mean Gaussian noise on the tip position (std per axis, m)
and the opening (rad), while the dataset records the expert's clean action as the label.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections import Counter, deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_chopsticks.data.lock import DatasetBusyError, dataset_lock
from lerobot_chopsticks.data.options import OutputDatasetConfig, interrupted_message, output_error
from lerobot_chopsticks.data.trajectory import EpisodeInfo, RawDataError, Trajectory, dart_source
from lerobot_chopsticks.env_settings import DEFAULTS
from lerobot_chopsticks.envs import ChopsticksEnvConfig
from lerobot_chopsticks.layout import ACTION_DIM, OPENING, POS

PAPER_EPISODES = 500  # successful demonstrations per object (paper, Appendix A)
# DART noise of seed s comes from default_rng([s, DART_STREAM]): deterministic per episode and
# independent of the env's stream (default_rng(s)) and the expert style's (sim/expert.py's STYLE_STREAM).
DART_STREAM = 1


@dataclass
class CollectEnvConfig(ChopsticksEnvConfig):
    """The env of the demonstrations: ``--env.task`` is required and the placement is random (the
    EnvConfig's default, the grid, is the evaluation's). Not registered: ``--env.type`` stays
    the one "chopsticks"."""

    # cube, ball20 or ball14 (required)
    task: str | None = None
    # random on the plate, or grid: cell seed mod 25
    placement: str = DEFAULTS.placement


@dataclass
class CollectConfig:
    """Scripted-expert demonstrations from the MuJoCo sim as a LeRobotDataset."""

    dataset: OutputDatasetConfig
    # A factory that raises without env.task: parsing without --env.task says so, by name.
    env: CollectEnvConfig = field(default_factory=CollectEnvConfig)
    # successful episodes to keep (the paper's 500)
    episodes: int = PAPER_EPISODES
    # give up after this many episodes (None: 3 x episodes + 10)
    max_attempts: int | None = None
    # simulation processes
    workers: int = min(2, os.cpu_count() or 1)
    # first env seed (None: 0, or after the largest seed when appending)
    seed_start: int | None = None
    # add the rendered camera (env.camera, env.observation_width x env.observation_height) as a video stream
    video: bool = False
    # DART: [POS_M,OPENING_RAD], execute the expert's action plus Gaussian noise of these stds (tip
    # position per axis in m, opening in rad) and record the clean action (None: off)
    dart_noise: tuple[float, float] | None = None
    # show a progress bar
    progress: bool = True

    def __post_init__(self):
        if self.dart_noise is not None and not all(0 <= std < np.inf for std in self.dart_noise):
            raise ValueError(f"dart_noise: each std must be finite and >= 0, got {list(self.dart_noise)}")


@dataclass(frozen=True)
class EpisodeResult:
    seed: int
    outcome: str  # "success", "timeout", "physics_error", "failed" or "error"
    trajectory: Trajectory | None = None  # only for successes
    message: str = ""  # for "error": the exception the episode raised


WORKER_NAME = "chopsticks-collect"  # of each worker process, for ps and tests


class SimulationError(RuntimeError):
    """The workers cannot go on (an env that could not start, a worker that died): collection stops."""


def _serve(conn, gym_kwargs: dict, video: bool, dart: tuple[float, float] | None) -> None:
    """A worker process: answers each seed received on ``conn`` with its ``EpisodeResult`` (a
    crashing episode is dropped and reported, not fatal), or with a ``SimulationError`` when the
    env could not be built; returns when the main process closes ``conn``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's: it stops the workers
    try:
        if video:
            os.environ.setdefault("MUJOCO_GL", "egl")
        from lerobot_chopsticks.sim.env import ChopsticksEnv
        from lerobot_chopsticks.sim.expert import ScriptedExpert

        env = ChopsticksEnv(**gym_kwargs)
        expert = ScriptedExpert(env.task)
        setup_error = None
    except Exception as err:
        setup_error = SimulationError(f"the simulation could not start: {type(err).__name__}: {err}")
    while True:
        try:
            seed = conn.recv()
        except EOFError:
            return
        try:
            reply = setup_error or _episode(env, expert, video, seed, dart)
        except Exception as err:
            reply = EpisodeResult(seed, "error", message=f"{type(err).__name__}: {err}")
        conn.send(reply)


def _episode(env, expert, video: bool, seed: int, dart: tuple[float, float] | None = None) -> EpisodeResult:
    """One episode; with ``dart`` (stds of the tip position, m, and opening, rad) the env executes
    the expert's action plus that noise and the clean action is recorded."""
    obs, info = env.reset(seed=seed)
    expert.reset(seed)
    if dart is not None:
        noise_std = np.zeros(ACTION_DIM)
        noise_std[POS], noise_std[OPENING] = dart
        noise_rng = np.random.default_rng([seed, DART_STREAM])
    states, actions, images = [], [], []
    while True:
        state = obs["agent_pos"]
        action = expert.act(state)
        states.append(state)
        actions.append(action)
        if video:
            images.append(env.camera_image())
        if dart is not None:
            action = action + noise_rng.normal(0.0, 1.0, ACTION_DIM) * noise_std
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    if info.get("physics_error"):
        return EpisodeResult(seed, "physics_error")
    if not info["is_success"]:
        return EpisodeResult(seed, "timeout" if truncated else "failed")
    episode_info = EpisodeInfo(
        trajectory_id=f"{env.task}_seed{seed}",
        object=env.task,
        placement=env.placement,
        seed=seed,
        success=True,
        model_error_seed=int(info["model_error_seed"]),
        source="sim" if dart is None else dart_source(*dart),
    )
    return EpisodeResult(
        seed,
        "success",
        Trajectory(
            episode_info, np.array(states), np.array(actions), images=np.array(images) if video else None
        ),
    )


def simulate(
    seeds: range,
    workers: int,
    gym_kwargs: dict,
    video: bool = False,
    dart: tuple[float, float] | None = None,
) -> Iterator[EpisodeResult]:
    """The ``EpisodeResult`` of each of ``seeds``, in seed order, from ``workers`` processes.

    Each worker has a pipe of its own and at most 2 seeds in flight, so the workers never run far
    ahead of the consumer, and stopping one (closing the iterator kills them all) cannot leave a
    lock held that another process waits on, as ``multiprocessing.Pool.terminate`` can. A worker
    that dies is an error naming its exit code.
    """
    import multiprocessing

    # Workers fork from a fresh single-threaded server that has imported this module (and so
    # LeRobot and torch) once; the sim itself is imported per worker, after MUJOCO_GL is set.
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([__name__])
    _start_fork_server()
    seed_iter = iter(seeds)
    pending: deque = deque()  # (process, connection) of each seed in flight, in seed order
    processes = []
    try:
        for _ in range(workers):
            conn, child_conn = context.Pipe()
            process = context.Process(
                target=_serve, args=(child_conn, gym_kwargs, video, dart), name=WORKER_NAME, daemon=True
            )
            process.start()
            child_conn.close()  # the worker's end: its death is then EOF here
            processes.append((process, conn))
        for worker in processes * 2:
            _submit(worker, seed_iter, pending)
        while pending:
            process, conn = worker = pending.popleft()
            try:
                reply = conn.recv()
            except (EOFError, OSError):  # the worker's end closed, or it died with a seed unread
                process.join(timeout=5)
                raise SimulationError(f"a simulation worker died (exit code {process.exitcode})") from None
            if isinstance(reply, Exception):
                raise reply
            yield reply
            _submit(worker, seed_iter, pending)
    finally:
        for process, conn in processes:
            process.kill()
            conn.close()
        for process, _ in processes:
            process.join()


def _start_fork_server() -> None:
    """Start the fork server with SIGINT ignored, which it and so every worker inherit: a Ctrl-C
    in the seconds while it imports LeRobot is the main process's alone, without a traceback."""
    import multiprocessing.forkserver
    import threading

    if threading.current_thread() is not threading.main_thread():  # signal handlers are the main thread's
        multiprocessing.forkserver.ensure_running()
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        multiprocessing.forkserver.ensure_running()
    finally:
        signal.signal(signal.SIGINT, previous)


def _submit(worker: tuple, seed_iter: Iterator[int], pending: deque) -> None:
    if (seed := next(seed_iter, None)) is not None:
        with contextlib.suppress(OSError):  # a dead worker: receiving its reply says so
            worker[1].send(seed)
        pending.append(worker)


def successful_trajectories(
    results: Iterator[EpisodeResult], episodes: int, dropped: Counter, on_result=None
) -> Iterator[Trajectory]:
    """The first ``episodes`` successful, valid trajectories; counts the others in ``dropped``."""
    from lerobot_chopsticks.data.trajectory import validate_trajectory
    from lerobot_chopsticks.layout import FPS

    kept = 0
    for result in results:
        trajectory = result.trajectory
        if trajectory is None:
            dropped[result.outcome] += 1
            if result.message:
                print(f"seed {result.seed}: {result.message}", file=sys.stderr)
        else:
            try:
                trajectory = validate_trajectory(trajectory, FPS)
            except RawDataError as err:
                print(f"seed {result.seed}: dropped invalid episode: {err}", file=sys.stderr)
                dropped["invalid"] += 1
                trajectory = None
        if on_result is not None:
            on_result(result)
        if trajectory is not None:
            kept += 1
            yield trajectory
            if kept >= episodes:
                return


@dataclass(frozen=True)
class CollectResult:
    """What ``collect_dataset`` did: the dataset written (None if nothing was), the episodes it
    simulated from ``seed_start``, and the dropped ones by reason."""

    summary: object | None  # lerobot_chopsticks.data.writer.WriteSummary
    attempts: int
    seed_start: int
    dropped: Counter

    def report(self) -> str:
        reasons = ", ".join(f"{n} {reason}" for reason, n in sorted(self.dropped.items())) or "none"
        kept = self.summary.episodes_written if self.summary else 0
        return (
            f"simulated {self.attempts} episodes (seeds from {self.seed_start}): kept "
            f"{kept}, dropped {sum(self.dropped.values())} ({reasons})"
        )

    def holds(self) -> str:
        return f"{self.summary.root} holds {self.summary.total_episodes} episodes ({self.summary.total_frames} frames)"


class CollectError(RuntimeError):
    """Collection stopped before ``episodes`` demonstrations were written; ``result`` says how far it got."""

    def __init__(self, message: str, result: CollectResult):
        super().__init__(message)
        self.result = result


def collect_dataset(
    env_cfg: ChopsticksEnvConfig,
    episodes: int,
    root: Path,
    repo_id: str,
    workers: int = 1,
    *,
    mode: str = "create",
    seed_start: int | None = None,
    max_attempts: int | None = None,
    video: bool = False,
    dart_noise: tuple[float, float] | None = None,
    progress: bool = True,
) -> CollectResult:
    """Write ``episodes`` successful scripted-expert demonstrations of ``env_cfg`` to ``root``.

    ``mode`` is "create", "overwrite" or "append"; ``seed_start`` defaults to 0, or to after the
    largest seed at ``root`` when appending; ``max_attempts`` to 3 x ``episodes`` + 10. Raises
    ``ValueError`` for bad arguments and ``CollectError`` when collection or writing fails
    (``KeyboardInterrupt`` after ``root`` is restored). ``lerobot-chopsticks collect`` and the
    ``reproduce`` pipeline both call this. Raises ``DatasetBusyError`` at once, writing nothing,
    while another process writes ``root``.
    """
    if episodes < 1 or workers < 1 or (max_attempts is not None and max_attempts < 1):
        raise ValueError("episodes, workers and max_attempts must be at least 1")
    # Locked from the read of the existing seeds to the swap: another writer is refused at once.
    with dataset_lock(root):
        return _collect_locked(
            env_cfg,
            episodes,
            Path(root),
            repo_id,
            workers,
            mode,
            seed_start,
            max_attempts,
            video,
            dart_noise,
            progress,
        )


def _collect_locked(
    env_cfg: ChopsticksEnvConfig,
    episodes: int,
    root: Path,
    repo_id: str,
    workers: int,
    mode: str,
    seed_start: int | None,
    max_attempts: int | None,
    video: bool,
    dart_noise: tuple[float, float] | None,
    progress: bool,
) -> CollectResult:
    from tqdm import tqdm

    from lerobot_chopsticks.data.writer import IncompleteDatasetError, read_episode_infos, write_dataset

    task = env_cfg.task
    if seed_start is None:
        existing_seeds = [i.seed for i in read_episode_infos(root)] if mode == "append" else []
        seed_start = max(existing_seeds, default=-1) + 1
    max_attempts = 3 * episodes + 10 if max_attempts is None else max_attempts

    dropped: Counter = Counter()
    bar = tqdm(total=episodes, unit="ep", desc=f"collect {task}", disable=not progress)
    attempts = 0

    def on_result(_: EpisodeResult) -> None:
        nonlocal attempts
        attempts += 1
        successes = attempts - sum(dropped.values())
        bar.set_postfix(success=f"{successes / attempts:.0%}", dropped=sum(dropped.values()), refresh=False)

    seeds = range(seed_start, seed_start + max_attempts)
    results = simulate(seeds, workers, env_cfg.gym_kwargs, video, dart_noise)
    trajectories = successful_trajectories(results, episodes, dropped, on_result)
    summary = error = None
    try:
        summary = write_dataset(
            trajectories,
            root,
            repo_id,
            task,
            mode,
            on_episode=lambda _: bar.update(1),
            min_episodes=episodes,
        )
    except IncompleteDatasetError as err:
        summary, error = err.summary, f"{max_attempts} attempts: {err}"
    except (ValueError, SimulationError) as err:
        error = str(err)
    except OSError as err:
        error = output_error(root, err)
    except KeyboardInterrupt:
        print(interrupted_message(root), file=sys.stderr)
        raise
    finally:
        results.close()  # stops the workers
        bar.close()
    result = CollectResult(summary, attempts, seed_start, dropped)
    if error is not None:
        raise CollectError(error, result)
    return result


def run(cfg: CollectConfig) -> int:
    from lerobot_chopsticks.data.hub import push_dataset

    try:
        result = collect_dataset(
            cfg.env,
            cfg.episodes,
            cfg.dataset.root,
            cfg.dataset.repo_id,
            cfg.workers,
            mode=cfg.dataset.mode,
            seed_start=cfg.seed_start,
            max_attempts=cfg.max_attempts,
            video=cfg.video,
            dart_noise=cfg.dart_noise,
            progress=cfg.progress,
        )
    except KeyboardInterrupt:
        return 130
    except DatasetBusyError as err:
        print(str(err), file=sys.stderr)
        return 1
    except CollectError as err:
        print(str(err), file=sys.stderr)
        print(err.result.report())
        return 1
    except ValueError as err:
        print(str(err), file=sys.stderr)
        return 2
    print(result.report())
    print(result.holds())
    if cfg.dataset.push_to_hub:
        push_dataset(result.summary.root, cfg.dataset.repo_id, private=cfg.dataset.private)
        print(f"pushed to https://huggingface.co/datasets/{cfg.dataset.repo_id}")
    return 0
