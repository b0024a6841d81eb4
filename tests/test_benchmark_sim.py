"""benchmarks/bench_sim.py at a tiny size: every part runs and reports each figure beside its floor (not timed)."""

import json
import os
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).parent.parent / "benchmarks" / "bench_sim.py"


def test_tiny_bench_sim_reports_figures_beside_their_floors(tmp_path):
    out = tmp_path / "bench_sim.json"
    argv = ["--steps", "20", "--reps", "2", "--cells", "1", "--styles", "mean", "--workers", "1"]
    result = subprocess.run(
        [sys.executable, str(BENCH), *argv, "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "MUJOCO_GL": "egl"},
        timeout=600,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "floor: bare mj_step x5, replayed" in result.stdout
    assert "IK answers handed back" in result.stdout
    found = json.loads(out.read_text())
    step = found["step"]
    assert (step["steps"], step["reps"]) == (20, 2)
    for clock in ("wall", "cpu"):
        figures = step[clock]
        for key in (
            "env_step_us",
            "env_step_no_ik_us",
            "replay_mj_step_x5_us",
            "still_mj_step_x5_us",
            "expert_act_us",
        ):
            assert figures[key] > 0, (clock, key)
        for key in (
            "replay_over_env_step",
            "still_over_env_step",
            "replay_over_env_step_no_ik",
            "still_over_env_step_no_ik",
            "expert_act_over_replay",
        ):
            assert figures[key] > 0, (clock, key)
    # On the process's CPU clock (other processes do not count): the env step holds the five
    # physics steps and more, and costs less with the IK's answers handed back.
    cpu = step["cpu"]
    assert cpu["replay_mj_step_x5_us"] < cpu["env_step_us"] and cpu["replay_over_env_step"] < 1
    assert cpu["env_step_no_ik_us"] < cpu["env_step_us"]
    assert found["ik"]["control"]["n"] == 40
    assert set(found["success"]["mean"]) == {"cube", "ball20", "ball14"}
