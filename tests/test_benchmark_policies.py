"""benchmarks/bench_policies.py at a tiny size: every part runs, the paper's policies and LeRobot's
ACT / Diffusion Policy from configs/, and reports each figure beside its floor (not timed)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_chopsticks.reproduce.pipeline import CONFIGS_DIR

pytestmark = pytest.mark.slow  # four lerobot-train runs, left out of the fast set (README)

ROOT = Path(__file__).parent.parent
BENCH = ROOT / "benchmarks" / "bench_policies.py"


def test_tiny_bench_policies_reports_chunking_policies_beside_the_papers(tmp_path):
    out = tmp_path / "bench_policies.json"
    argv = ["--frames", "1200", "--queries", "250", "--train-steps", "3", "--train-steps-short", "2"]
    result = subprocess.run(
        [sys.executable, str(BENCH), *argv, "--chunk-train-steps", "2", "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=900,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "bare MLP p50" in result.stdout
    assert "beside the paper's policies' select_action p50" in result.stdout
    found = json.loads(out.read_text())

    select = found["select_action"]
    assert select["torch_threads"] == 1 and select["queries"] == 250
    for name in ("noise_bc", "knn", "bc_knn_ensemble"):
        assert (
            select[name]["all"]["n"] == 240 and 0 < select[name]["all"]["p50"] <= select[name]["all"]["p99"]
        )
    for name, per_chunk in (("act", 100), ("diffusion", 32)):
        figures = select[name]
        assert figures["n_action_steps"] == per_chunk and figures["parameters"] > 0
        refill, pop = figures["refill"], figures["pop"]
        assert refill["n"] + pop["n"] == figures["all"]["n"] == 240
        # a refill after the 10 warm-up calls every n_action_steps calls
        assert refill["n"] == len(range(per_chunk * (10 // per_chunk + 1), 250, per_chunk))
        assert refill["p50"] > pop["p50"] > 0 and figures["processors"]["p50"] > 0

    train = found["train"]
    assert train["noise_bc"]["steady_steps_per_s"] > 0 and train["noise_bc"]["bare_loop_steps_per_s"] > 0
    for name in ("act", "diffusion"):
        config = json.loads((CONFIGS_DIR / f"{name}.json").read_text())
        assert train[name]["batch_size"] == config["batch_size"]
        assert (train[name]["steps_logged"], train[name]["steps_kept"]) == (2, 1)
        assert train[name]["steps_per_s"] > 0
        row = found["paper_scale"][name]
        assert row["train_steps"] == config["steps"]
        assert row["row_h"] == pytest.approx(3 * (row["train_h_per_object"] + row["eval_h_per_object"]))
