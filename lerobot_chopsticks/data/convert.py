"""``lerobot-chopsticks convert SRC --root DIR --repo-id USER/NAME``: raw demonstrations recorded
elsewhere (docs/DATA.md) to the same LeRobotDataset that ``collect`` produces.

Every file is read and validated before anything is written; any problem aborts with a report
naming file, row and field, unless ``--skip-invalid`` converts the valid rest.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from lerobot_chopsticks.data.options import (
    add_output_arguments,
    interrupted_message,
    output_error,
    write_mode,
)
from lerobot_chopsticks.data.trajectory import (
    DEFAULT_QUAT_TOLERANCE,
    DEFAULT_TIMESTAMP_TOLERANCE_S,
    RawDataError,
    Trajectory,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("src", type=Path, help="a raw trajectory file, or a directory searched recursively")
    parser.add_argument(
        "--task",
        metavar="OBJECT",
        help="the object of every trajectory (cube, ball20, ball14); required if files have no object column",
    )
    parser.add_argument(
        "--skip-invalid", action="store_true", help="report invalid trajectories and convert the rest"
    )
    parser.add_argument(
        "--quat-tolerance", type=float, default=DEFAULT_QUAT_TOLERANCE, help="| |q| - 1 | renormalised"
    )
    parser.add_argument(
        "--timestamp-tolerance",
        type=float,
        default=DEFAULT_TIMESTAMP_TOLERANCE_S,
        help="max distance (s) of a timestamp from the fps grid",
    )
    add_output_arguments(parser)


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


def run(args: argparse.Namespace) -> int:
    from lerobot_chopsticks.data.hub import push_dataset
    from lerobot_chopsticks.data.raw import find_raw_files
    from lerobot_chopsticks.data.writer import read_episode_infos, write_dataset

    try:
        files = find_raw_files(args.src)
    except FileNotFoundError as err:
        print(str(err), file=sys.stderr)
        return 2
    if not files:
        print(f"{args.src}: no .npz, .csv or .parquet file found", file=sys.stderr)
        return 2
    mode = write_mode(args)
    existing = [i.trajectory_id for i in read_episode_infos(args.root)] if mode == "append" else []
    src_root = args.src if args.src.is_dir() else None
    valid, errors = load_trajectories(
        files, src_root, args.task, existing, args.quat_tolerance, args.timestamp_tolerance
    )
    for err in errors:
        print(f"invalid: {err}", file=sys.stderr)
    if errors and not args.skip_invalid:
        print(
            f"{len(errors)} of {len(files)} file(s) invalid; nothing written (--skip-invalid converts the rest)",
            file=sys.stderr,
        )
        return 1
    if not valid:
        print("no valid trajectory; nothing written", file=sys.stderr)
        return 1
    object_name = valid[0].info.object
    try:
        summary = write_dataset(valid, args.root, args.repo_id, object_name, mode)
    except ValueError as err:
        print(str(err), file=sys.stderr)
        return 1
    except OSError as err:
        print(output_error(args.root, err), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(interrupted_message(args.root), file=sys.stderr)
        return 130
    print(
        f"converted {summary.episodes_written} trajectories ({summary.frames_written} frames), skipped "
        f"{len(errors)} invalid; {summary.root} now holds {summary.total_episodes} episodes "
        f"({summary.total_frames} frames) of '{object_name}'"
    )
    if args.push_to_hub:
        push_dataset(summary.root, args.repo_id, private=args.private)
        print(f"pushed to https://huggingface.co/datasets/{args.repo_id}")
    return 0
