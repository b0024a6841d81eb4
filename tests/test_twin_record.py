"""LeRobot's CLIs on the real robot's backend, the hardware stood in for by the twin: lerobot-calibrate,
lerobot-rollout (episodic: it records) with the scripted expert as the policy, lerobot-replay
(tests/twin/session.py; the numbers of a longer session: benchmarks/bench_twin_record.py)."""

import pytest
from twin.session import session

from lerobot_chopsticks.layout import FPS

pytestmark = pytest.mark.slow  # end-to-end runs, left out of the fast set (README)


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


def test_the_expert_picks_the_cube_on_the_twin_through_lerobots_clis(tmp_path):
    found = session("cube", seed=0, episodes=1, episode_time_s=15.0, work=tmp_path)
    assert found["episodes_recorded"] == 1
    assert found["twin_success"], found  # the sim's own check: the cube held 1 s in the air
    assert found["frames"] > 0.5 * FPS * 15.0, found  # a loop paced at 100 Hz, on a loaded machine
    # One tick on the wire: a Sync Read of Present_Position and a Sync Write of Goal_Position.
    assert 2 <= found["wire_per_tick"]["host_packets"] < 2.5, found
