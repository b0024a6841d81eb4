"""Normal runs print no traceback: a tiny ``lerobot-chopsticks collect`` and a short
``lerobot-eval`` of the expert, each in its own process as a user runs them.

Guards against LeRobot logging torchcodec's load errors (one traceback per FFmpeg version it
tries) when FFmpeg's shared libraries are missing; ``scripts/setup.sh`` installs them.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # end-to-end runs, left out of the fast set (README)

ROOT = Path(__file__).resolve().parents[1]


def run(args: list[str], cwd: Path) -> str:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    result = subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env, cwd=cwd)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-4000:]
    return output


COLLECT = [
    "collect",
    "--env.task=cube",
    "--episodes=1",
    "--workers=1",
    "--dataset.root=ds",
    "--progress=false",
]
EVAL = [
    "--env.type=chopsticks",
    "--env.episode_length=30",
    "--policy.type=chopsticks_expert",
    "--eval.n_episodes=1",
    "--eval.batch_size=1",
    "--output_dir=eval",
]


@pytest.mark.parametrize(
    "args",
    [
        pytest.param(
            ["-m", "lerobot_chopsticks.cli", *COLLECT, "--dataset.repo_id=local/cube"], id="collect"
        ),
        pytest.param(["-m", "lerobot.scripts.lerobot_eval", *EVAL], id="lerobot-eval"),
    ],
)
def test_no_traceback_in_the_output(args, tmp_path):
    output = run(args, tmp_path)
    assert "Traceback" not in output, output[:4000]
    assert "torchcodec" not in output, output[:4000]
