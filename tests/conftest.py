"""Test-wide settings: offscreen rendering and no Hub access."""

import os
import signal
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco
os.environ.setdefault("HF_HUB_OFFLINE", "1")
# The Ctrl-C tests send SIGINT to the commands they start, which inherit its disposition; a suite
# started in the background by a non-interactive shell (`make test &`, `nohup ... &`) has SIGINT
# ignored, and so would every command it starts.
signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def ray_alone(tmp_path_factory):
    """One Ray-using test at a time on this machine, across pytest-xdist's workers: the Ray head
    fixture ends with ``ray stop --force``, which stops every Ray instance here, another test's too."""
    import fcntl
    import tempfile

    with open(Path(tempfile.gettempdir()) / "lerobot_chopsticks_tests_ray.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield
