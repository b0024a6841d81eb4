"""Writing trajectories as a LeRobotDataset v3.0, all or nothing.

Only LeRobot's dataset API writes: ``LeRobotDataset.create`` / ``resume``, ``add_frame``,
``save_episode`` (which computes the statistics the LeRobot way) and ``finalize``. The
dataset is built in a staging directory beside ``root`` and moved into place at the end, so
a failure leaves ``root`` as it was; fewer episodes than required go beside it (``<root>.partial``).
Appending copies the existing dataset into staging and resumes it there; its earlier files are
not rewritten (LeRobot starts new parquet files). A staging directory holds a marker naming its
process, so that the next run removes those of killed runs. A run holds the root's lock
(lock.py) throughout: a second writer is refused instead of swapping its dataset over the first's.

Per-episode metadata (:class:`EpisodeInfo`) is stored as extra columns of LeRobot's own
``meta/episodes/*/*.parquet``, so it is pushed with the dataset, kept by LeRobot's merge
tools and usable in ``LeRobotDataset(..., episode_filter=lambda ep: ep["seed"] < 100)``.
"""

from __future__ import annotations

import contextlib
import glob
import json
import logging
import os
import shutil
import socket
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import get_type_hints

import datasets
import lerobot.datasets.dataset_writer as dataset_writer
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.utils.constants import ACTION, DEFAULT_FEATURES, OBS_ENV_STATE, OBS_STATE

from lerobot_chopsticks.data.features import ROBOT_TYPE, dataset_features
from lerobot_chopsticks.data.lock import dataset_lock
from lerobot_chopsticks.data.trajectory import EpisodeInfo, Trajectory
from lerobot_chopsticks.layout import CAMERA, FPS, OBJECT

IMAGE_KEY = f"observation.images.{CAMERA}"
EPISODES_DIR = "meta/episodes"
_ARROW_TYPES = {str: pa.string(), int: pa.int64(), bool: pa.bool_()}
EPISODE_COLUMNS: dict[str, pa.DataType] = {
    name: _ARROW_TYPES[hint] for name, hint in get_type_hints(EpisodeInfo).items()
}
STAGING_MARKER = "lerobot_chopsticks_staging.json"  # {"host": ..., "pid": ...} of the writing process

logger = logging.getLogger(__name__)


class DatasetExistsError(FileExistsError):
    pass


@dataclass(frozen=True)
class WriteSummary:
    root: Path
    episodes_written: int
    frames_written: int
    total_episodes: int
    total_frames: int


class IncompleteDatasetError(RuntimeError):
    """Fewer episodes than required: ``root`` was left as it was, ``summary.root`` holds them."""

    def __init__(self, message: str, summary: WriteSummary):
        super().__init__(message)
        self.summary = summary


def task_string(object_name: str) -> str:
    """The dataset's task (language instruction) for one object, as defined by the scene."""
    from lerobot_chopsticks.objects import object_spec

    return object_spec(object_name).task  # a ValueError naming the known objects for another name


def is_dataset(root: Path) -> bool:
    return (Path(root) / "meta" / "info.json").is_file()


def _unknown_episode(episode_index: int) -> EpisodeInfo:
    """Metadata of an episode written by another tool (e.g. lerobot-record) without our columns."""
    return EpisodeInfo(trajectory_id=f"episode_{episode_index}", object="")


def read_episode_infos(root: Path) -> list[EpisodeInfo]:
    """The per-episode metadata of the dataset at ``root``, in episode order."""
    infos: dict[int, EpisodeInfo] = {}
    for path in sorted((Path(root) / EPISODES_DIR).glob("*/*.parquet")):
        table = pq.read_table(path)
        indices = table.column("episode_index").to_pylist()
        if set(EPISODE_COLUMNS) <= set(table.column_names):
            rows = table.select(list(EPISODE_COLUMNS)).to_pylist()
            infos.update((i, EpisodeInfo(**row)) for i, row in zip(indices, rows, strict=True))
        else:
            infos.update((i, _unknown_episode(i)) for i in indices)
    return [infos[i] for i in sorted(infos)]


def _comparable(features: dict) -> dict:
    """(dtype, shape, names) of each feature but LeRobot's defaults: no video info, shapes as tuples."""
    return {
        key: (ft["dtype"], tuple(ft["shape"]), list(ft["names"]) if ft["names"] else None)
        for key, ft in features.items()
        if key not in DEFAULT_FEATURES
    }


def check_appendable(
    meta: LeRobotDatasetMetadata, camera_shape: tuple[int, int, int] | None, object_name: str, root: Path
) -> None:
    """Raise ValueError unless trajectories of ``object_name`` with these features can be appended
    to the dataset at ``root`` (``meta`` may be of its staging copy)."""
    expected = _comparable(dataset_features(camera_shape))
    if OBS_ENV_STATE not in meta.features and OBS_STATE in meta.features:
        raise ValueError(
            f"cannot append, the dataset has no {OBS_ENV_STATE} (written before it was added, or by "
            f"lerobot-record); add it first with: lerobot-chopsticks upgrade --root={root}"
        )
    if meta.fps != FPS or _comparable(meta.features) != expected:
        raise ValueError(
            f"cannot append, the dataset has fps {meta.fps} and features {_comparable(meta.features)}, "
            f"the new trajectories fps {FPS} and features {expected}"
        )
    task = task_string(object_name)
    existing = set(meta.tasks.index) if meta.tasks is not None else set()
    if existing - {task}:
        raise ValueError(
            f"cannot append object '{object_name}' (task '{task}') to a dataset of tasks {sorted(existing)}"
        )


def _add_episode_columns(root: Path, infos: dict[int, EpisodeInfo]) -> None:
    """Add the EpisodeInfo columns to every episodes file that lacks them (the new ones)."""
    for path in sorted((root / EPISODES_DIR).glob("*/*.parquet")):
        table = pq.read_table(path)
        if set(EPISODE_COLUMNS) <= set(table.column_names):
            continue
        rows = [infos.get(i) or _unknown_episode(i) for i in table.column("episode_index").to_pylist()]
        for name, arrow_type in EPISODE_COLUMNS.items():
            table = table.append_column(name, pa.array([getattr(r, name) for r in rows], arrow_type))
        pq.write_table(table, path)


def restore_episode_infos(root: Path, infos: list[EpisodeInfo]) -> None:
    """Give episode ``i`` of the dataset at ``root`` the metadata ``infos[i]`` where its episodes
    files lack the columns: LeRobot's ``split_dataset`` (``lerobot-edit-dataset split``) drops them."""
    _add_episode_columns(Path(root), dict(enumerate(infos)))


@contextlib.contextmanager
def _skip_noop_image_embedding() -> Iterator[None]:
    """Skip LeRobot's image embedding for episodes without ``image`` columns.

    ``save_episode`` passes every episode through ``datasets``' ``embed_table_storage`` row by
    row (about 85% of its time for our 19-float frames, see benchmarks/bench_data.py), yet that
    call only changes tables with image columns; ours have none (cameras are stored as video),
    so it is the identity. Without this, writing alone would take most of the 10-minute budget
    of paper-scale collection. Tables with images still go through LeRobot's function.
    """
    original = dataset_writer.embed_images

    def embed_images(dataset):
        if any(isinstance(feature, datasets.Image) for feature in dataset.features.values()):
            return original(dataset)
        return dataset

    dataset_writer.embed_images = embed_images
    try:
        yield
    finally:
        dataset_writer.embed_images = original


def move_into_place(work: Path, root: Path, staging: Path) -> None:
    if root.exists():
        previous = staging / "previous"
        root.rename(previous)
        try:
            work.rename(root)
        except OSError:
            previous.rename(root)
            raise
    else:
        work.rename(root)


def _check_target(root: Path, mode: str) -> None:
    if mode not in ("create", "overwrite", "append"):
        raise ValueError(f"mode must be create, overwrite or append, not {mode!r}")
    if root.exists() and not root.is_dir():
        raise NotADirectoryError(f"{root} is a file, not a dataset directory")
    exists = root.exists() and any(root.iterdir())
    if exists and mode == "create":
        raise DatasetExistsError(
            f"{root} already exists; pass --dataset.overwrite=true to replace it or --dataset.append=true to add to it"
        )
    if mode == "append" and not is_dataset(root):
        raise FileNotFoundError(f"{root}: no LeRobotDataset to append to")
    if exists and mode == "overwrite" and not is_dataset(root):
        raise DatasetExistsError(f"{root} exists and is not a LeRobotDataset; refusing to overwrite it")


def partial_path(root: Path) -> Path:
    """Where a run that wrote fewer episodes than required leaves them, beside ``root``."""
    return root.with_name(f"{root.name}.partial")


def make_staging(root: Path) -> Path:
    staging = Path(tempfile.mkdtemp(prefix=f".{root.name}.staging-", dir=root.parent))
    owner = {"host": socket.gethostname(), "pid": os.getpid()}
    try:
        (staging / STAGING_MARKER).write_text(json.dumps(owner))
    except OSError as err:  # a full disk: without its marker, the directory would stay for good
        shutil.rmtree(staging, ignore_errors=True)
        err.filename = err.filename or str(staging)
        raise
    return staging


def _is_running(owner: dict) -> bool:
    """Whether the process that wrote a staging marker may still run (always, if on another host)."""
    if owner.get("host") != socket.gethostname():
        return True
    try:
        os.kill(int(owner["pid"]), 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # a live process of another user
        pass
    return True


def remove_stale_staging(root: Path) -> None:
    """Remove the staging directories of ``root`` whose process is gone (a run killed by SIGKILL).

    Only directories with this module's marker are removed; others are reported and left. A run
    killed between the two renames of the final swap left the previous dataset in its staging
    directory and no ``root``: it is moved back first.
    """
    for staging in sorted(root.parent.glob(f".{glob.escape(root.name)}.staging-*")):
        try:
            owner = json.loads((staging / STAGING_MARKER).read_text())
        except (OSError, ValueError):
            logger.warning(f"{staging}: not a staging directory of this project (no marker); left as is")
            continue
        if _is_running(owner):
            logger.warning(f"{staging}: staging directory of a running process ({owner}); left as is")
            continue
        previous = staging / "previous"
        if previous.is_dir() and not root.exists():
            previous.rename(root)
            logger.warning(f"restored {root} from {previous} (a run was killed while replacing it)")
        shutil.rmtree(staging)
        logger.warning(f"removed {staging}, left by a run that was killed (process {owner['pid']})")


def _open(
    work: Path, root: Path, repo_id: str, first: Trajectory, resumed: LeRobotDataset | None
) -> LeRobotDataset:
    """The dataset that takes ``first``: ``resumed`` if its features and task match, else a new one."""
    camera_shape = None if first.images is None else tuple(first.images.shape[1:])
    if resumed is not None:
        check_appendable(resumed.meta, camera_shape, first.info.object, root)
        return resumed
    features = dataset_features(camera_shape)
    return LeRobotDataset.create(
        repo_id, FPS, features, root=work, robot_type=ROBOT_TYPE, use_videos=camera_shape is not None
    )


def write_dataset(
    trajectories: Iterable[Trajectory],
    root: Path,
    repo_id: str,
    object_name: str,
    mode: str = "create",
    on_episode: Callable[[Trajectory], None] | None = None,
    min_episodes: int = 1,
) -> WriteSummary:
    """Write validated trajectories of one object to the LeRobotDataset at ``root``.

    ``mode``: "create" (``root`` must not hold a dataset), "overwrite" or "append". Trajectories
    with ``images`` add the ``observation.images.front`` video stream (LeRobot's encoder).
    ``trajectories`` may be a generator (collection writes while workers simulate);
    ``on_episode`` is called after each saved episode. Raises ValueError when nothing is written
    and IncompleteDatasetError when fewer than ``min_episodes`` are (``root`` is left as it was).
    """
    root = Path(root).resolve()
    with dataset_lock(root):
        return _write_locked(trajectories, root, repo_id, object_name, mode, on_episode, min_episodes)


def _write_locked(
    trajectories: Iterable[Trajectory],
    root: Path,
    repo_id: str,
    object_name: str,
    mode: str,
    on_episode: Callable[[Trajectory], None] | None,
    min_episodes: int,
) -> WriteSummary:
    """``write_dataset`` while holding the root's lock (the root resolved)."""
    remove_stale_staging(root)
    _check_target(root, mode)
    task = task_string(object_name)
    root.parent.mkdir(parents=True, exist_ok=True)
    staging = make_staging(root)
    work = staging / "dataset"
    resumed = dataset = None
    infos: dict[int, EpisodeInfo] = {}  # new episode index -> its metadata
    frames = 0
    try:
        if mode == "append":
            copy_dataset(root, work)
            resumed = LeRobotDataset.resume(repo_id, root=work)
        with _skip_noop_image_embedding():
            for traj in trajectories:
                if traj.info.object != object_name:
                    raise ValueError(f"{traj.info.source}: object '{traj.info.object}', not '{object_name}'")
                if dataset is None:
                    try:
                        dataset = _open(work, root, repo_id, traj, resumed)
                    except ValueError as err:
                        raise ValueError(f"{root}: {err}") from None
                _save_episode(dataset, traj, task)
                infos[dataset.meta.total_episodes - 1] = traj.info
                frames += len(traj)
                if on_episode is not None:
                    on_episode(traj)
            if dataset is None:
                raise ValueError("no valid trajectory to write; nothing was written")
            dataset.finalize()
        _add_episode_columns(work, infos)
        summary = WriteSummary(
            root, len(infos), frames, dataset.meta.total_episodes, dataset.meta.total_frames
        )
        if len(infos) < min_episodes:
            raise _set_aside(work, summary, min_episodes)
        move_into_place(work, root, staging)
    except BaseException as err:
        opened = dataset if dataset is not None else resumed
        if opened is not None:
            close_abandoned(opened)
        if isinstance(err, OSError) and err.filename is None:
            err.filename = str(work)  # pyarrow's errors name no file
        raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return summary


def close_abandoned(dataset: LeRobotDataset) -> None:
    """Close LeRobot's writers of a dataset that is about to be removed, so that nothing writes it again.

    ``finalize`` flushes and closes them, but an error (a full disk) can stop it part-way; its
    ``__del__`` then tries again once the staging directory is gone and the space it held is free,
    and the metadata writer re-creates ``meta/episodes/.../file-*.parquet`` (``mkdir(parents=True)``)
    as a directory without the project's marker that nothing removes. What ``finalize`` left is
    dropped: the buffered episode metadata is cleared, the parquet writers are closed and everything
    is marked finalized (LeRobot's own flags, which make ``finalize`` and ``__del__`` no-ops).
    """
    with contextlib.suppress(Exception):
        dataset.finalize()
    meta, episode_writer = dataset.meta, dataset.writer
    meta._metadata_buffer.clear()
    for owner in (meta, episode_writer):
        if owner is None:
            continue
        if getattr(owner, "_pq_writer", None) is not None:
            with contextlib.suppress(Exception):
                owner._pq_writer.close()
            owner._pq_writer = None
        owner._finalized = True
    dataset._is_finalized = True


class _CopyError(Exception):
    """Carries a copy's OSError out of ``shutil.copytree``, which would turn it into a string."""


def _copy_file(src: str, dst: str) -> None:
    try:
        shutil.copy2(src, dst)
    except OSError as err:
        raise _CopyError(err) from None


def copy_dataset(root: Path, work: Path) -> None:
    """``shutil.copytree(root, work)`` that stops at the first failing file with its OSError.

    ``copytree`` goes on after an error and raises ``shutil.Error`` with a list of (source,
    destination, message) tuples and no errno, so a full disk was reported as that list.
    """
    try:
        shutil.copytree(root, work, copy_function=_copy_file)
    except _CopyError as failed:
        raise failed.args[0] from None


def _set_aside(work: Path, summary: WriteSummary, min_episodes: int) -> IncompleteDatasetError:
    """Move an incomplete dataset to ``partial_path(root)`` (replacing an earlier one) and say so."""
    partial = partial_path(summary.root)
    if is_dataset(partial):
        shutil.rmtree(partial)
    work.rename(partial)
    return IncompleteDatasetError(
        f"only {summary.episodes_written} of {min_episodes} episodes written: {summary.root} was left "
        f"as it was, the new dataset ({summary.total_episodes} episodes) is in {partial}",
        replace(summary, root=partial),
    )


def _save_episode(dataset: LeRobotDataset, traj: Trajectory, task: str) -> None:
    states = traj.states.astype(np.float32)
    actions = traj.actions.astype(np.float32)
    for i in range(len(traj)):
        frame = {OBS_STATE: states[i], OBS_ENV_STATE: states[i, OBJECT], ACTION: actions[i], "task": task}
        if traj.images is not None:
            frame[IMAGE_KEY] = traj.images[i]
        dataset.add_frame(frame)
    dataset.save_episode()
