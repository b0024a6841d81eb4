"""One writer per dataset: an exclusive ``flock`` on a lock file beside the root.

The writers build a dataset in a staging directory and swap it in at the end (writer.py); two
runs for one root would both swap, and the later one's dataset replaces the earlier one's, so
episodes are lost without an error. A run holds the lock on ``.<name>.lock`` (beside the root,
not in it: the root is renamed by the swap) from before it reads the existing dataset until the
swap is done. The kernel releases a ``flock`` when its process ends, however it ends (SIGKILL,
power loss of the host), so a dead run's lock is never stale. The lock file stays: removing it
would let a waiting run lock a file that a new run no longer sees. It holds the holder's pid,
for the message. Taken again by its own process (collect locks the run, write_dataset again),
the lock is counted, not re-taken: a second ``flock`` on a new descriptor would block itself.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

_held: dict[Path, tuple[int, int]] = {}  # lock file -> (descriptor, depth) of this process


class DatasetBusyError(RuntimeError):
    """Another process writes the dataset: this run wrote nothing."""


def lock_path(root: Path) -> Path:
    root = Path(root).resolve()
    return root.with_name(f".{root.name}.lock")


@contextlib.contextmanager
def dataset_lock(root: Path) -> Iterator[None]:
    """Hold the exclusive write lock of the dataset at ``root``; raise DatasetBusyError at once
    (not waiting) if another process holds it, naming the root and that process."""
    root = Path(root).resolve()
    path = lock_path(root)
    if path in _held:
        fd, depth = _held[path]
        _held[path] = (fd, depth + 1)
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            if not isinstance(err, BlockingIOError):  # e.g. a file system without locks
                raise
            raise DatasetBusyError(
                f"{root} is being written by another process (pid {holder}, lock {path}); "
                "nothing was written, wait for it to end"
            ) from None
        with contextlib.suppress(OSError):  # a full disk: the lock holds, the writing reports it
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        _held[path] = (fd, 1)
    try:
        yield
    finally:
        fd, depth = _held.pop(path)
        if depth > 1:
            _held[path] = (fd, depth - 1)
        else:
            os.close(fd)  # releases the flock
