"""benchmarks/soak.py at its --tiny size: both phases run to the end and report memory (not timed)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # end-to-end runs, left out of the fast set (README)

SOAK = Path(__file__).parent.parent / "benchmarks" / "soak.py"


def test_tiny_soak_runs_both_phases_and_reports_memory(tmp_path):
    out = tmp_path / "soak.json"
    result = subprocess.run(
        [sys.executable, str(SOAK), "--tiny", "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    found = json.loads(out.read_text())
    episodes, record = found["episodes"], found["record"]
    assert episodes["episodes"] == 3 and sum(episodes["outcomes"].values()) == 3
    assert (record["steps"], record["episodes"], record["rejected_messages"]) == (300, 3, 0)
    for phase in (episodes, record):
        assert 0 < phase["rss_start_mb"] <= phase["rss_peak_mb"]
        assert phase["rss_end_mb"] <= phase["rss_peak_mb"]
        assert phase["flat"] == (phase["growth_after_warm_up_mb"] <= found["flat_mb"])
    # Warnings are counted by kind: a long run must not warn, but for Pinocchio's import of hppfcl
    # (its own deprecation, once, at import) and LeRobot's record loop on a machine too loaded to
    # keep 100 Hz (a test run's other worker beside it): timing, not a fault of the loop.
    hppfcl = "DeprecationWarning Please update your 'hppfcl' imports to 'coal'"
    slow_loop = "WARNING Record loop is running slower (# Hz) than the target FPS (# Hz)."
    assert found["warnings"].get(hppfcl, 1) == 1, found["warnings"]
    assert all(kind == hppfcl or kind.startswith(slow_loop) for kind in found["warnings"]), found["warnings"]
