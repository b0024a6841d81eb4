"""``lerobot-chopsticks convert --src=SRC --dataset.root=DIR --dataset.repo_id=USER/NAME``: raw
demonstrations recorded elsewhere (docs/DATA.md) to the same LeRobotDataset that ``collect`` produces.

Every file is read and validated before anything is written; any problem aborts with a report
naming file, row and field, unless ``--skip_invalid=true`` converts the valid rest.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from pathlib import Path

from lerobot_chopsticks.data.lock import DatasetBusyError, dataset_lock
from lerobot_chopsticks.data.options import OutputDatasetConfig, interrupted_message, output_error
from lerobot_chopsticks.data.trajectory import (
    DEFAULT_QUAT_TOLERANCE,
    DEFAULT_TIMESTAMP_TOLERANCE_S,
    RawDataError,
    Trajectory,
)


@dataclass
class ConvertConfig:
    """Raw demonstrations (.npz, .csv, .parquet; docs/DATA.md) to a LeRobotDataset."""

    # a raw trajectory file, or a directory searched recursively
    src: Path
    dataset: OutputDatasetConfig
    # the object of every trajectory (cube, ball20, ball14); required if files have no object column
    task: str | None = None
    # report invalid trajectories and convert the rest
    skip_invalid: bool = False
    # | |q| - 1 | renormalised
    quat_tolerance: float = DEFAULT_QUAT_TOLERANCE
    # max distance (s) of a timestamp from the fps grid
    timestamp_tolerance: float = DEFAULT_TIMESTAMP_TOLERANCE_S


def load_trajectories(
    files: list[Path],
    src_root: Path | None,
    declared_object: str | None,
    existing_ids: list[str],
    quat_tolerance: float = DEFAULT_QUAT_TOLERANCE,
    timestamp_tolerance_s: float = DEFAULT_TIMESTAMP_TOLERANCE_S,
) -> tuple[list[Trajectory], list[RawDataError]]:
    """Read and validate every file; return the valid trajectories and one error per invalid file."""
    from lerobot_chopsticks.data.raw import read_raw
    from lerobot_chopsticks.data.trajectory import check_collection, validate_trajectory
    from lerobot_chopsticks.data.writer import task_string
    from lerobot_chopsticks.layout import FPS

    valid: list[Trajectory] = []
    errors: list[RawDataError] = []
    for path in files:
        try:
            traj = read_raw(path, src_root)
            if not traj.info.object:
                if declared_object is None:
                    raise RawDataError(str(path), "no object column and no --task given", field="object")
                traj = replace(traj, info=replace(traj.info, object=declared_object))
            try:
                task_string(traj.info.object)
            except ValueError as err:
                raise RawDataError(str(path), str(err), field="object") from None
            valid.append(validate_trajectory(traj, FPS, quat_tolerance, timestamp_tolerance_s))
        except RawDataError as err:
            errors.append(err)
    rejected = check_collection([t.info for t in valid], declared_object, existing_ids)
    bad_sources = {err.source for err in rejected}
    return [t for t in valid if t.info.source not in bad_sources], errors + rejected


def run(cfg: ConvertConfig) -> int:
    from lerobot_chopsticks.data.raw import find_raw_files

    try:
        files = find_raw_files(cfg.src)
    except FileNotFoundError as err:
        print(str(err), file=sys.stderr)
        return 2
    if not files:
        print(f"{cfg.src}: no .npz, .csv or .parquet file found", file=sys.stderr)
        return 2
    out = cfg.dataset
    try:
        # Locked from the read of the existing ids to the swap: another writer is refused at once.
        with dataset_lock(out.root):
            return _convert_locked(cfg, files)
    except DatasetBusyError as err:
        print(str(err), file=sys.stderr)
        return 1


def _convert_locked(cfg: ConvertConfig, files: list[Path]) -> int:
    from lerobot_chopsticks.data.hub import push_dataset
    from lerobot_chopsticks.data.writer import read_episode_infos, write_dataset

    out = cfg.dataset
    existing = [i.trajectory_id for i in read_episode_infos(out.root)] if out.mode == "append" else []
    src_root = cfg.src if cfg.src.is_dir() else None
    valid, errors = load_trajectories(
        files, src_root, cfg.task, existing, cfg.quat_tolerance, cfg.timestamp_tolerance
    )
    for err in errors:
        print(f"invalid: {err}", file=sys.stderr)
    if errors and not cfg.skip_invalid:
        print(
            f"{len(errors)} of {len(files)} file(s) invalid; nothing written (--skip_invalid=true converts the rest)",
            file=sys.stderr,
        )
        return 1
    if not valid:
        print("no valid trajectory; nothing written", file=sys.stderr)
        return 1
    object_name = valid[0].info.object
    try:
        summary = write_dataset(valid, out.root, out.repo_id, object_name, out.mode)
    except ValueError as err:
        print(str(err), file=sys.stderr)
        return 1
    except OSError as err:
        print(output_error(out.root, err), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(interrupted_message(out.root), file=sys.stderr)
        return 130
    print(
        f"converted {summary.episodes_written} trajectories ({summary.frames_written} frames), skipped "
        f"{len(errors)} invalid; {summary.root} now holds {summary.total_episodes} episodes "
        f"({summary.total_frames} frames) of '{object_name}'"
    )
    if out.push_to_hub:
        push_dataset(summary.root, out.repo_id, private=out.private)
        print(f"pushed to https://huggingface.co/datasets/{out.repo_id}")
    return 0
