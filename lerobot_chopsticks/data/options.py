"""Command-line options shared by ``collect`` and ``convert`` (cheap to import: argparse only)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_output_arguments(parser: argparse.ArgumentParser) -> None:
    out = parser.add_argument_group("output dataset")
    out.add_argument("--root", type=Path, required=True, help="directory of the LeRobotDataset")
    out.add_argument("--repo-id", required=True, help="USER/NAME on the Hugging Face Hub")
    existing = out.add_mutually_exclusive_group()
    existing.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --root")
    existing.add_argument(
        "--append", action="store_true", help="add episodes to the existing dataset at --root"
    )
    out.add_argument(
        "--push-to-hub",
        action="store_true",
        help="push the result with LeRobot's push_to_hub and a dataset card",
    )
    out.add_argument("--private", action="store_true", help="with --push-to-hub: create a private repository")


def write_mode(args: argparse.Namespace) -> str:
    return "overwrite" if args.overwrite else "append" if args.append else "create"


def interrupted_message(root: Path) -> str:
    """What Ctrl-C during writing kept and removed (write_dataset cleans up before it re-raises)."""
    return f"interrupted: {root} is as it was before this run; the unfinished new dataset was removed"


def output_error(root: Path, err: OSError) -> str:
    """One line for an OSError of writing ``root``: the writer's own name ``root``, the system's
    (no errno) name another path, e.g. the staging directory in a read-only location."""
    if err.errno is None:
        return str(err)
    return f"cannot write the dataset {root}: {err.strerror} ({err.filename})"
