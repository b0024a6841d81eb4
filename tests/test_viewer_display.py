"""The live view and keyboard teleoperation for real, under a virtual X display (Xvfb).

The robot runs in child processes (GLFW and pynput hold the display until the process exits);
xdotool types the keys, which pynput reads through the X server like a person's.
"""

import importlib.util
import os
import queue
import select
import shutil
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from lerobot_chopsticks.layout import ACTION_NAMES

pytestmark = pytest.mark.slow  # end-to-end runs, left out of the fast set (README)

TIMEOUT_S = 240  # bound of every wait on a child process (its start took 60 s beside another test)
VIEWER_TITLE = "MuJoCo"  # MuJoCo's viewer names its window "MuJoCo : <model>"

for tool in ("Xvfb", "xdotool"):
    if shutil.which(tool) is None:
        pytest.skip(f"{tool} is not installed (scripts/setup.sh installs it)", allow_module_level=True)
if importlib.util.find_spec("pynput") is None:
    pytest.skip("pynput is not installed (the teleop extra; scripts/setup.sh)", allow_module_level=True)


@pytest.fixture
def display():
    """A fresh Xvfb server; its display name (":N"). Stopped, with its windows, afterwards."""
    read_fd, write_fd = os.pipe()
    server = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write_fd), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
        pass_fds=(write_fd,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write_fd)
    try:
        ready, _, _ = select.select([read_fd], [], [], 10)
        number = os.read(read_fd, 16).decode().strip() if ready else ""
        if not number:
            pytest.fail("Xvfb did not report a display within 10 s")
        yield f":{number}"
    finally:
        os.close(read_fd)
        server.terminate()
        try:
            server.wait(timeout=5)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


def child_env(display: str) -> dict:
    return {**os.environ, "DISPLAY": display, "MUJOCO_GL": "egl"}


def xdotool(display: str, *args: str) -> str:
    done = subprocess.run(
        ["xdotool", *args], env={**os.environ, "DISPLAY": display}, capture_output=True, text=True, timeout=10
    )
    return done.stdout


def viewer_windows(display: str) -> list[str]:
    return xdotool(display, "search", "--name", VIEWER_TITLE).split()


def window_image(display: str, window: str) -> np.ndarray:
    from Xlib import X
    from Xlib import display as xdisplay

    connection = xdisplay.Display(display)
    try:
        target = connection.create_resource_object("window", int(window))
        geometry = target.get_geometry()
        raw = target.get_image(0, 0, geometry.width, geometry.height, X.ZPixmap, 0xFFFFFFFF).data
        return np.frombuffer(raw, dtype=np.uint8).reshape(geometry.height, geometry.width, 4)[..., :3]
    finally:
        connection.close()


def changed_pixels(image: np.ndarray, reference: np.ndarray) -> int:
    return int((np.abs(image.astype(int) - reference).max(axis=-1) > 40).sum())


class Child:
    """A child process whose output lines a thread collects, so that every wait is bounded."""

    def __init__(self, args: list[str], env: dict):
        self.process = subprocess.Popen(
            args, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        self.lines: list[str] = []
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self._queue.put(line)
        self._queue.put(None)

    def wait_for(self, text: str, timeout_s: float = TIMEOUT_S) -> str:
        """The next line that starts with text."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self._queue.get(timeout=left)
            except queue.Empty:
                break
            if line is None:
                break
            self.lines.append(line)
            if line.startswith(text):
                return line
        pytest.fail(f"no {text!r} within {timeout_s} s; output:\n{self.output()}")

    def wait_for_text(self, text: str, timeout_s: float = TIMEOUT_S) -> str:
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            line = self.wait_for("", left)
            if text in line:
                return line
        pytest.fail(f"no {text!r} within {timeout_s} s; output:\n{self.output()}")

    def send(self, line: str) -> None:
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()

    def finish(self, timeout_s: float = TIMEOUT_S) -> int:
        """Wait for the exit and the rest of the output."""
        returncode = self.process.wait(timeout=timeout_s)
        self._reader.join(timeout=timeout_s)
        while (line := self._queue.get_nowait()) is not None:
            self.lines.append(line)
        return returncode

    def output(self) -> str:
        return "".join(self.lines)

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


@pytest.fixture
def children():
    started: list[Child] = []
    yield lambda args, env: started.append(Child(args, env)) or started[-1]
    for child in started:
        child.kill()


# The robot with its viewer, stepped by commands on stdin: "move" lifts the tips 5 cm in 1 s of
# simulated time; the next line disconnects it.
VIEWER_CHILD = f"""
import logging
logging.basicConfig(level=logging.INFO)
from lerobot_chopsticks.robots.chopsticks.chopsticks import ChopsticksRobot
from lerobot_chopsticks.robots.chopsticks.config_chopsticks import ChopsticksRobotConfig
names = {list(ACTION_NAMES)}
robot = ChopsticksRobot(ChopsticksRobotConfig(viewer=True, fps=20, model_error=0, actuation_noise=0))
robot.connect()
obs = robot.get_observation()
target = {{name: obs[name] for name in names}}
print("open", robot.env.data.time, flush=True)
input()
target[names[2]] += 0.05
for _ in range(20):
    robot.send_action(target)
print("moved", robot.env.data.time, flush=True)
input()
robot.disconnect()
print("disconnected", flush=True)
"""


def test_viewer_shows_the_moving_scene_and_disconnect_closes_it(display, children):
    child = children([sys.executable, "-c", VIEWER_CHILD], child_env(display))
    opened_at = float(child.wait_for("open").split()[1])
    windows = viewer_windows(display)
    assert len(windows) == 1
    before = window_image(display, windows[0])
    child.send("")
    moved_at = float(child.wait_for("moved").split()[1])
    assert moved_at == pytest.approx(opened_at + 1.0)
    deadline = time.monotonic() + 10  # the view redraws at its own pace: wait for the new frame
    while changed_pixels(window_image(display, windows[0]), before) < 500:
        assert time.monotonic() < deadline, "the view did not change while the tips moved up"
        time.sleep(0.1)
    child.send("")
    child.wait_for("disconnected")
    assert child.finish() == 0, child.output()
    assert viewer_windows(display) == []


def record_args(tmp_path, root) -> list[str]:
    return [
        "--robot.type=chopsticks",
        "--robot.viewer=true",
        "--robot.fps=20",
        "--robot.model_error=0",
        "--robot.actuation_noise=0",
        f"--robot.calibration_dir={tmp_path / 'calibration'}",
        "--teleop.type=chopsticks_keyboard",
        f"--teleop.calibration_dir={tmp_path / 'calibration'}",
        "--dataset.repo_id=local/chopsticks_keyboard",
        f"--dataset.root={root}",
        "--dataset.fps=20",
        "--dataset.single_task=move the tips",
        "--dataset.episode_time_s=4",
        "--dataset.num_episodes=1",
        "--dataset.reset_time_s=0",
        "--dataset.push_to_hub=false",
        "--dataset.no_stamp=true",
        "--play_sounds=false",
    ]


def hold(display: str, key: str, seconds: float) -> None:
    xdotool(display, "keydown", key)
    time.sleep(seconds)
    xdotool(display, "keyup", key)


def test_keyboard_teleoperation_with_the_viewer_records_the_tips_moving(display, children, tmp_path):
    """Up (-y) then right shift (+z), each held 1 s at 20 Hz: 20 frames of 1 mm along each axis."""
    from lerobot.datasets import LeRobotDataset
    from lerobot.utils.constants import ACTION, OBS_STATE

    root = tmp_path / "dataset"
    record = shutil.which("lerobot-record", path=os.path.dirname(sys.executable))
    child = children([record, *record_args(tmp_path, root)], child_env(display))
    child.wait_for_text("Recording episode 0")
    assert len(viewer_windows(display)) == 1
    time.sleep(0.3)
    hold(display, "Up", 1.0)
    time.sleep(0.3)
    hold(display, "Shift_R", 1.0)
    assert child.finish() == 0, child.output()
    assert viewer_windows(display) == []

    dataset = LeRobotDataset("local/chopsticks_keyboard", root=root)
    actions = np.stack([np.asarray(a) for a in dataset.hf_dataset[ACTION]])[:, :3]
    states = np.stack([np.asarray(s) for s in dataset.hf_dataset[OBS_STATE]])[:, :3]
    assert dataset.num_episodes == 1 and len(actions) > 60
    moved = actions[-1] - actions[0]
    assert moved[0] == pytest.approx(0.0, abs=1e-6)  # no x key
    assert -0.026 < moved[1] < -0.014  # up arrow: -y
    assert 0.014 < moved[2] < 0.026  # right shift: +z
    np.testing.assert_allclose(states[-1], actions[-1], atol=3e-3)  # the tips followed
