"""Each recorded episode in parquet files of its own, closed when it is saved (``--robot.episode_files=true``).

LeRobot's writer (0.6) appends every episode to one open data file (``data/chunk-000/file-000.parquet``,
a new one only past ``data_files_size_in_mb``, 100 MB: hours of this robot's frames) and buffers
the episodes' metadata (10 at a time) for one open ``meta/episodes`` file. A parquet file is readable
only once closed (its footer holds the schema and where the row groups are), so a recording killed
outright (SIGKILL, a power cut) loses every episode it saved: the data file has no footer, there
is no ``meta/episodes``, yet ``info.json`` counts the episodes. docs/DATA.md has the measurements.

With :func:`close_each_episode`, LeRobot's own size checks see a file limit of 0 while an episode
is saved, so they start a new data file, episodes file and video file for it, and the data and
episodes files are closed at the end of ``save_episode``: what a kill finds is the saved episodes
in complete files and the metadata that counts them, which ``LeRobotDataset`` loads (the episode
being recorded is lost). The limits in ``info.json`` stay LeRobot's (it refuses a 0 there). The
cost is a few small files per episode.
"""

from __future__ import annotations

import contextlib
import functools
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

_installed = False


def close_each_episode() -> None:
    """Make every LeRobot dataset of this process write each episode to its own, closed files.

    Wraps two methods of LeRobot's classes (a process-wide change: the robot's flag asks for it in
    the recording process); idempotent.
    """
    global _installed
    if _installed:
        return
    from lerobot.datasets import dataset_metadata, dataset_writer
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.dataset_writer import DatasetWriter
    from lerobot.datasets.utils import INFO_PATH, STATS_PATH

    save_data = DatasetWriter._save_episode_data
    save_video = DatasetWriter._save_episode_video
    save_metadata = LeRobotDatasetMetadata._save_episode_metadata

    @functools.wraps(save_data)
    def save_episode_data(self, *args, **kwargs):
        with _no_size_limit(self._meta.info, "data_files_size_in_mb"):
            metadata = save_data(self, *args, **kwargs)
        self.close_writer()  # writes the footer now, not at finalize()
        return metadata

    @functools.wraps(save_video)
    def save_episode_video(self, *args, **kwargs):
        with _no_size_limit(self._meta.info, "video_files_size_in_mb"):
            return save_video(self, *args, **kwargs)  # moved in whole, not concatenated to the last

    @functools.wraps(save_metadata)
    def save_episode_metadata(self, *args, **kwargs):
        with _no_size_limit(self.info, "data_files_size_in_mb"):
            save_metadata(self, *args, **kwargs)
        self._close_writer()  # flushes the buffer and writes the footer

    # info.json and stats.json are rewritten at every save; a kill in the middle left an empty
    # info.json and a root that does not load (experiments/kill_recording.py): write them whole.
    dataset_metadata.write_info = _replacing(dataset_metadata.write_info, INFO_PATH)
    dataset_metadata.write_stats = _replacing(dataset_metadata.write_stats, STATS_PATH)
    dataset_writer.write_info = dataset_metadata.write_info
    DatasetWriter._save_episode_data = save_episode_data
    DatasetWriter._save_episode_video = save_episode_video
    LeRobotDatasetMetadata._save_episode_metadata = save_episode_metadata
    _installed = True


@contextlib.contextmanager
def _no_size_limit(info, limit: str) -> Iterator[None]:
    """LeRobot's file size limit ``limit`` of ``info`` at 0: its check starts a new file."""
    value = getattr(info, limit)
    setattr(info, limit, 0)
    try:
        yield
    finally:
        setattr(info, limit, value)


def _replacing(write, relative: str):
    """LeRobot's ``write(data, root)`` of ``root / relative`` made atomic: it writes into a fresh
    folder in ``root`` (same file system), whose file then replaces the target in one rename."""

    @functools.wraps(write)
    def write_whole(data, root: Path) -> None:
        target = Path(root) / relative
        with tempfile.TemporaryDirectory(prefix=".writing-", dir=root) as folder:
            write(data, Path(folder))
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(Path(folder) / relative, target)

    return write_whole
