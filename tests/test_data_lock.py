"""One writer per dataset: a second process is refused while the first writes, and a killed
writer's lock is released by the kernel (data/lock.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_data_convert import REPO, convert, make_raw

from lerobot_chopsticks.cli import main
from lerobot_chopsticks.data import lock
from lerobot_chopsticks.data.lock import DatasetBusyError, dataset_lock, lock_path
from lerobot_chopsticks.data.synthetic import synthetic_trajectory
from lerobot_chopsticks.data.writer import read_episode_infos, write_dataset

# lock.py in a process of its own, loaded by path: without the package (LeRobot), it starts in ms.
HOLDER = """
import importlib.util, sys
spec = importlib.util.spec_from_file_location("lock", sys.argv[1])
lock = importlib.util.module_from_spec(spec)
spec.loader.exec_module(lock)
with lock.dataset_lock(sys.argv[2]):
    print("locked", flush=True)
    sys.stdin.read()
"""


def start_holder(root: Path) -> subprocess.Popen:
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, lock.__file__, str(root)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout.readline() == "locked\n"
    return holder


def busy_line(root: Path, pid: int) -> str:
    return (
        f"{root.resolve()} is being written by another process (pid {pid}, lock {lock_path(root)}); "
        "nothing was written, wait for it to end"
    )


def test_every_writer_is_refused_while_another_process_holds_the_lock(tmp_path, capsys):
    make_raw(tmp_path / "raw", seeds=(0,), suffixes=(".npz",))
    root = tmp_path / "ds"
    write_dataset([synthetic_trajectory(7, length=20)], root, REPO, "ball14")
    before = sorted(p.read_bytes() for p in root.rglob("*") if p.is_file())
    holder = start_holder(root)
    try:
        assert convert(tmp_path / "raw", root, "--dataset.append=true") == 1
        assert capsys.readouterr().err.splitlines() == [busy_line(root, holder.pid)]
        collect = ["collect", "--env.task=ball14", f"--dataset.root={root}", f"--dataset.repo_id={REPO}"]
        assert main([*collect, "--dataset.overwrite=true", "--episodes=1", "--progress=false"]) == 1
        assert capsys.readouterr().err.splitlines() == [busy_line(root, holder.pid)]
        assert main(["upgrade", f"--root={root}"]) == 1
        assert capsys.readouterr().err.splitlines() == [busy_line(root, holder.pid)]
        with pytest.raises(DatasetBusyError):  # the writer itself (dagger's aggregation calls it)
            write_dataset([synthetic_trajectory(8, length=20)], root, REPO, "ball14", "append")
    finally:
        holder.stdin.close()
        holder.wait(timeout=10)
    assert sorted(p.read_bytes() for p in root.rglob("*") if p.is_file()) == before
    assert not [p for p in tmp_path.iterdir() if ".staging-" in p.name]
    assert convert(tmp_path / "raw", root, "--dataset.append=true") == 0  # free again
    assert [i.seed for i in read_episode_infos(root)] == [7, 0]


def test_the_lock_of_a_killed_process_is_not_stale(tmp_path):
    root = tmp_path / "ds"
    holder = start_holder(root)
    holder.send_signal(signal.SIGKILL)
    holder.wait(timeout=10)
    holder.stdin.close()
    assert lock_path(root).read_text() == f"{holder.pid}\n"  # the dead holder's pid stays in the file
    write_dataset([synthetic_trajectory(0, length=20)], root, REPO, "ball14")
    assert [i.seed for i in read_episode_infos(root)] == [0]


def test_the_lock_is_released_on_an_error_and_taken_again_by_its_own_process(tmp_path):
    root = tmp_path / "ds"
    with pytest.raises(RuntimeError), dataset_lock(root), dataset_lock(root):  # counted, not re-taken
        raise RuntimeError("a failing run")
    holder = start_holder(root)  # another process gets it
    holder.stdin.close()
    assert holder.wait(timeout=10) == 0


@pytest.mark.slow
def test_two_collect_runs_at_once_one_is_refused(tmp_path):
    """The fault of issue 32 with real commands: before the lock, both exited 0 and the later
    run's dataset replaced the earlier one's."""
    root = tmp_path / "ds"
    command = [sys.executable, "-m", "lerobot_chopsticks.cli", "collect", "--env.task=ball14"]
    command += [f"--dataset.root={root}", f"--dataset.repo_id={REPO}", "--workers=1", "--progress=false"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    # Long enough to be collecting still after the second run (a CLI start-up, seconds): 100
    # episodes took 15 s once the bytecode was compiled, and were done before the Ctrl-C.
    first = subprocess.Popen([*command, "--episodes=3000"], env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (lock_path(root).exists() and lock_path(root).read_text() == f"{first.pid}\n"):
        assert time.monotonic() < deadline and first.poll() is None
        time.sleep(0.2)
    second = subprocess.run([*command, "--episodes=1"], env=env, capture_output=True, text=True, timeout=300)
    # Ctrl-C once the first is collecting (its first episode written), not while its worker pool
    # starts: multiprocessing's Pool can print a traceback for a worker it was starting (DATA.md).
    while not list(tmp_path.glob(".ds.staging-*/**/*.parquet")):
        assert time.monotonic() < deadline + 240 and first.poll() is None
        time.sleep(0.2)
    assert first.poll() is None  # still collecting
    first.send_signal(signal.SIGINT)
    _, first_err = first.communicate(timeout=300)  # its fork server may still be importing LeRobot
    assert (second.returncode, second.stderr.splitlines()) == (1, [busy_line(root, first.pid)])
    assert first.returncode == 130 and first_err.splitlines()[-1].startswith(f"interrupted: {root}"), (
        first_err
    )
    assert not root.exists() and not [p for p in tmp_path.iterdir() if ".staging-" in p.name]
