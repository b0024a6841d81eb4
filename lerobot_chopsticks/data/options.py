"""The output dataset of ``collect`` and ``convert``: ``--dataset.repo_id``, ``--dataset.root``
as in ``lerobot-record`` (cheap to import: no LeRobot)."""

from __future__ import annotations

import errno
from dataclasses import dataclass
from pathlib import Path


@dataclass
class OutputDatasetConfig:
    # USER/NAME on the Hugging Face Hub (required)
    repo_id: str
    # directory of the LeRobotDataset (required)
    root: Path
    # replace an existing dataset at root
    overwrite: bool = False
    # add episodes to the existing dataset at root
    append: bool = False
    # push the result with LeRobot's push_to_hub and a dataset card
    push_to_hub: bool = False
    # with push_to_hub: create a private repository
    private: bool = False

    def __post_init__(self):
        if self.overwrite and self.append:
            raise ValueError("dataset.overwrite and dataset.append exclude each other")

    @property
    def mode(self) -> str:
        """``write_dataset``'s mode."""
        return "overwrite" if self.overwrite else "append" if self.append else "create"


def interrupted_message(root: Path) -> str:
    """What Ctrl-C during writing kept and removed (write_dataset cleans up before it re-raises)."""
    return f"interrupted: {root} is as it was before this run; the unfinished new dataset was removed"


def output_error(root: Path, err: OSError) -> str:
    """One line for an OSError of writing ``root``: the writer's own name ``root``, the system's
    (no errno) name another path, e.g. the staging directory in a read-only location.

    A full disk is said in the same words wherever it happens: pyarrow's message ("Error writing
    bytes to file. Detail: ...") names no file (the writer adds its staging directory), a copy's
    names the source first and the destination, which ran out of space, second."""
    if err.errno is None:
        return str(err)
    if err.errno == errno.ENOSPC:
        return (
            f"cannot write the dataset {root}: no space left on the device ({err.filename2 or err.filename})"
        )
    return f"cannot write the dataset {root}: {err.strerror} ({err.filename})"
