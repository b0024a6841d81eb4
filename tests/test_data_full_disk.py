"""A full disk on a real small file system (a 3 MB tmpfs): the dataset is left as it was, nothing
stays behind (not even what LeRobot's metadata writer would flush from ``__del__``), and the
error is one line (issue 32, items 2 and 3)."""

from __future__ import annotations

import gc
import os
import subprocess
from pathlib import Path

import pytest
from test_data_convert import REPO, convert, make_raw

from lerobot_chopsticks.data.synthetic import synthetic_trajectory
from lerobot_chopsticks.data.writer import write_dataset


@pytest.fixture
def small_fs(tmp_path):
    """A 3 MB tmpfs at ``tmp_path / "fs"`` (needs the right to mount: root, outside a container's limits)."""
    mount = tmp_path / "fs"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {done.stderr.decode().strip()}")
    yield mount
    subprocess.run(["umount", "--lazy", str(mount)], check=True)


def fill(mount: Path, free_kb: int) -> None:
    """Leave about ``free_kb`` KiB free on ``mount``."""
    stat = os.statvfs(mount)
    (mount / "filler").write_bytes(b"\0" * (stat.f_bavail * stat.f_frsize - free_kb * 1024))


def files(root: Path) -> dict[Path, bytes]:
    return {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def leftovers(mount: Path) -> list[str]:
    gc.collect()  # LeRobot's writers flush from __del__: after it, nothing may reappear
    return sorted(p.name for p in mount.iterdir() if ".staging-" in p.name)


@pytest.mark.parametrize("free_kb", [0, 100, 200])
def test_a_full_disk_while_creating_leaves_nothing_and_says_so_in_one_line(
    small_fs, tmp_path, capsys, free_kb
):
    """With 100 and 200 KiB an episode's data file ran out; LeRobot's metadata writer then flushed
    its buffer from ``__del__``, after the cleanup, and re-created
    ``.ds.staging-*/dataset/meta/episodes/chunk-000/file-000.parquet``, which no run removes."""
    make_raw(tmp_path / "raw", seeds=range(12), suffixes=[".npz"] * 12, length=400)
    root = small_fs / "ds"
    fill(small_fs, free_kb)
    assert convert(tmp_path / "raw", root) == 1
    assert not root.exists() and leftovers(small_fs) == []
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(
        f"cannot write the dataset {root}: no space left on the device ({small_fs}/.ds.staging-"
    )


def test_a_full_disk_while_copying_for_an_append_keeps_the_dataset_and_says_so_in_one_line(
    small_fs, tmp_path, capsys
):
    """The copy of the existing dataset ran out: the message was shutil.Error's list of tuples."""
    root = small_fs / "ds"
    write_dataset([synthetic_trajectory(seed, length=50) for seed in range(2)], root, REPO, "ball14")
    before = files(root)
    fill(small_fs, sum(len(data) for data in before.values()) // 1024 // 2)
    make_raw(tmp_path / "raw", seeds=(5,), suffixes=(".npz",))
    assert convert(tmp_path / "raw", root, "--dataset.append=true") == 1
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(
        f"cannot write the dataset {root}: no space left on the device ({small_fs}/.ds.staging-"
    )
    assert files(root) == before and leftovers(small_fs) == []
