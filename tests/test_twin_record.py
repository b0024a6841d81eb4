"""LeRobot's CLIs on the real robot's backend, the hardware stood in for by the twin: lerobot-calibrate,
lerobot-rollout (episodic: it records) with the scripted expert as the policy, lerobot-replay
(tests/twin/session.py; the numbers of a longer session: benchmarks/bench_twin_record.py)."""

import pytest
from twin.session import session

from lerobot_chopsticks.layout import FPS

# End-to-end runs, left out of the fast set (README) and of make test: real-time sessions that a
# loaded machine can starve (make test-twin runs them alone).
pytestmark = [pytest.mark.slow, pytest.mark.twin_session]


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


def test_a_servo_lost_while_recording_stops_with_its_name_and_keeps_the_saved_episode(tmp_path):
    import threading
    import time

    from lerobot.datasets import LeRobotDataset
    from twin.session import calibrate, expert_policy, record, robot_args, tracked_twin

    root = tmp_path / "dataset"
    with tracked_twin("cube", seed=0) as (twin, tracker, _):
        args = robot_args(twin, tracker, tmp_path / "calibration")
        calibrate(twin, args)
        twin.reset_traffic()

        def lose_the_elbow() -> None:  # during the second episode: 400 control ticks of 2 packets in
            while twin.traffic().host_packets < 2 * 400:
                time.sleep(0.05)
            twin.silence("elbow_pitch")

        threading.Thread(target=lose_the_elbow, daemon=True).start()
        with pytest.raises(RuntimeError, match=r"servo 'elbow_pitch' \(id 3, xm430-w350\): no valid answer"):
            record(
                args, expert_policy("cube", tmp_path / "expert"), root, "cube", episodes=3, episode_time_s=3.0
            )
        torque = {name: twin.servo(name).get("Torque_Enable") for name in twin.servos}
    assert [name for name, on in torque.items() if on] == ["elbow_pitch"]  # every other servo is off
    dataset = LeRobotDataset("local/rollout_chopsticks_twin_cube", root=root)
    assert dataset.num_episodes >= 1  # the first episode, saved before the fault (and the part of the second)
    assert dataset.meta.episodes["length"][0] > 0.5 * FPS * 3.0
