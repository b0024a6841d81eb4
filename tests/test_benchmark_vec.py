"""benchmarks/bench_vec.py and bench_train_data.py at a tiny size: every part runs and reports its figures (not timed)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = (
    pytest.mark.slow
)  # async workers, a collection and a lerobot-train run; left out of the fast set (README)

BENCHMARKS = Path(__file__).parent.parent / "benchmarks"


def run_bench(name: str, argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    result = subprocess.run(
        [sys.executable, str(BENCHMARKS / name), *argv],
        capture_output=True,
        text=True,
        cwd=cwd,
        env={**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"},
        timeout=900,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return result


def test_tiny_bench_vec_reports_sync_async_and_the_collector_beside_the_bare_env(tmp_path):
    out = tmp_path / "bench_vec.json"
    argv = ["--envs", "2", "--steps", "3", "--render", "--workers", "1", "--episodes", "1", "--out", str(out)]
    result = run_bench("bench_vec.py", argv, tmp_path)
    assert "bare ChopsticksEnv" in result.stdout
    found = json.loads(out.read_text())
    assert found["bare"]["steps_per_s"] > 0
    rows = {(row["vector_env"], row["render"]): row for row in found["vector"]}
    assert set(rows) == {
        (env, render) for env in ("SyncVectorEnv", "AsyncVectorEnv") for render in (False, True)
    }
    for row in rows.values():
        assert row["steps_per_s"] > 0 and row["over_bare"] > 0 and row["cpu_us_per_step"] >= 0  # 10 ms ticks
        assert row["frames_rendered"] == (2 * 3 if row["render"] else 0)
    (collect,) = found["collect"]
    assert collect["workers"] == 1 and collect["frames"] > 0 and collect["frames_per_s"] > 0


def test_tiny_bench_train_data_reports_the_loader_and_lerobot_train_beside_the_bare_loop(tmp_path):
    data = tmp_path / "data"
    subprocess.run(
        [str(Path(sys.executable).parent / "lerobot-chopsticks"), "collect", "--env.task=cube", "--episodes=1",
         f"--dataset.root={data}", "--dataset.repo_id=local/tiny", "--workers=1", "--progress=false"],
        check=True, capture_output=True, cwd=tmp_path, timeout=600,
    )  # fmt: skip
    out = tmp_path / "bench_train_data.json"
    argv = ["--repo-id", "local/tiny", "--root", str(data), "--batches", "1", "--train-steps", "2"]
    run_bench("bench_train_data.py", [*argv, "--options", "num_workers=0", "--out", str(out)], tmp_path)
    found = json.loads(out.read_text())
    assert found["fetch"]["per_item_s_per_batch"] > 0 and found["bare_loop_steps_per_s"] > 0
    (train,) = found["train"]
    assert train["option"] == "num_workers=0" and train["steady_steps_per_s"] > 0
