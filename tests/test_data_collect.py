"""``lerobot-chopsticks collect``: scripted expert in the MuJoCo sim -> LeRobotDataset."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
from lerobot.datasets import LeRobotDataset

from lerobot_chopsticks.cli import main
from lerobot_chopsticks.data.synthetic import synthetic_trajectory
from lerobot_chopsticks.data.writer import partial_path, read_episode_infos, task_string, write_dataset

REPO = "tester/chopsticks_collect"


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


def collect(root, *flags: str) -> int:
    dataset = [f"--dataset.root={root}", f"--dataset.repo_id={REPO}"]
    return main(["collect", "--env.task=ball14", *dataset, "--progress=false", *flags])


def test_two_workers_give_the_same_dataset_as_one_and_append_continues_the_seeds(tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    assert collect(one, "--episodes=2", "--workers=1") == 0
    assert collect(two, "--episodes=2", "--workers=2") == 0
    data = "data/chunk-000/file-000.parquet"
    assert pq.read_table(one / data).equals(pq.read_table(two / data))
    infos = read_episode_infos(one)
    assert infos == read_episode_infos(two)
    assert [(i.object, i.placement, i.source, i.success) for i in infos] == [
        ("ball14", "random", "sim", True)
    ] * 2
    assert [i.seed for i in infos] == sorted(i.seed for i in infos)

    ds = LeRobotDataset(REPO, root=one)
    assert ds.meta.fps == 100 and list(ds.meta.tasks.index) == [task_string("ball14")]
    assert ds.meta.total_frames == sum(ds.meta.episodes["length"]) and ds.meta.total_frames > 100

    assert collect(one, "--episodes=1", "--workers=1", "--dataset.append=true") == 0
    appended = read_episode_infos(one)
    assert appended[:2] == infos and appended[2].seed > max(i.seed for i in infos)


def test_the_command_writes_what_the_typed_entry_point_writes(tmp_path):
    from lerobot_chopsticks.data.collect import CollectEnvConfig, collect_dataset

    cli, typed = tmp_path / "cli", tmp_path / "typed"
    assert collect(cli, "--episodes=1", "--workers=1", "--env.model_error=0.5", "--seed_start=3") == 0
    env_cfg = CollectEnvConfig(task="ball14", model_error=0.5)
    collect_dataset(env_cfg, 1, typed, REPO, 1, seed_start=3, progress=False)
    data = "data/chunk-000/file-000.parquet"
    assert pq.read_table(cli / data).equals(pq.read_table(typed / data))
    assert read_episode_infos(cli) == read_episode_infos(typed)
    assert [(i.seed, i.placement) for i in read_episode_infos(cli)] == [(3, "random")]


def test_failures_are_counted_by_reason_and_nothing_is_written(tmp_path, capsys):
    root = tmp_path / "ds"
    # 30 steps are far too short to pick up the ball: every episode times out.
    assert collect(root, "--episodes=2", "--max_attempts=2", "--env.episode_length=30") == 1
    captured = capsys.readouterr()
    assert "no valid trajectory" in captured.err
    assert "simulated 2 episodes (seeds from 0): kept 0, dropped 2 (2 timeout)" in captured.out
    assert not root.exists()


def test_an_env_that_cannot_start_stops_collection(tmp_path, capsys):
    root = tmp_path / "ds"
    assert collect(root, "--episodes=1", "--workers=1", "--env.actuation_noise=-1") == 1
    assert "the simulation could not start" in capsys.readouterr().err
    assert not root.exists()


def collect_workers() -> list:
    import multiprocessing

    from lerobot_chopsticks.data.collect import WORKER_NAME

    return [p for p in multiprocessing.active_children() if p.name == WORKER_NAME]


def test_a_worker_that_dies_stops_the_results_with_its_exit_code_and_closing_stops_the_others():
    from lerobot_chopsticks.data.collect import CollectEnvConfig, SimulationError, simulate

    results = simulate(range(20), 2, CollectEnvConfig(task="ball14", episode_length=30).gym_kwargs)
    assert next(results).outcome == "timeout"
    first, second = collect_workers()
    first.kill()
    with pytest.raises(SimulationError, match=r"a simulation worker died \(exit code -9\)"):
        for _ in results:
            pass
    assert second.exitcode is not None and not collect_workers()

    results = simulate(range(20), 2, CollectEnvConfig(task="ball14", episode_length=30).gym_kwargs)
    next(results)
    results.close()  # what collection does once it has its episodes
    assert not collect_workers()


def test_video_adds_the_camera_stream_through_lerobots_encoder(tmp_path, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    root = tmp_path / "ds"
    size = ("--env.observation_width=64", "--env.observation_height=48")
    assert collect(root, "--episodes=1", "--workers=1", "--video=true", *size) == 0
    ds = LeRobotDataset(REPO, root=root)
    feature = ds.meta.features["observation.images.front"]
    assert feature["dtype"] == "video" and tuple(feature["shape"]) == (48, 64, 3)
    assert len(list((root / "videos").rglob("*.mp4"))) == 1
    frame = ds[5]["observation.images.front"]
    assert frame.shape == (3, 48, 64) and 0.0 < float(frame.mean()) < 1.0


def files(root) -> dict:
    return {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def test_a_failed_overwrite_keeps_the_old_dataset_byte_identical(tmp_path, capsys):
    root = tmp_path / "ds"
    write_dataset([synthetic_trajectory(seed, length=20) for seed in range(3)], root, REPO, "ball14")
    before = files(root)
    # One attempt cannot give 2 episodes: the run fails, the old dataset stays, the new one goes beside.
    assert collect(root, "--dataset.overwrite=true", "--episodes=2", "--max_attempts=1", "--workers=1") == 1
    assert files(root) == before
    err = capsys.readouterr().err
    assert f"{root} was left as it was" in err and str(partial_path(root)) in err
    assert [i.seed for i in read_episode_infos(partial_path(root))] == [0]
    assert not [p for p in tmp_path.iterdir() if ".staging-" in p.name]


def test_max_attempts_must_be_positive(tmp_path, capsys):
    assert collect(tmp_path / "ds", "--episodes=1", "--max_attempts=0") == 2
    assert "max_attempts must be at least 1" in capsys.readouterr().err


DART = (0.002, 0.01)  # tip position std per axis (m), opening std (rad)


def dart_episode(seed: int, dart):
    """``collect``'s episode in an env that records the actions it executes."""
    from lerobot_chopsticks.data.collect import _episode
    from lerobot_chopsticks.sim.env import ChopsticksEnv
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    env, executed = ChopsticksEnv("ball14", placement="random"), []
    step = env.step
    env.step = lambda action: (executed.append(np.array(action)), step(action))[1]
    result = _episode(env, ScriptedExpert("ball14"), False, seed, dart)
    assert result.outcome == "success"
    return result.trajectory, np.array(executed)


def test_dart_records_the_clean_expert_labels_and_executes_them_with_seeded_noise():
    from lerobot_chopsticks.layout import OPENING, POS, QUAT
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    traj, executed = dart_episode(0, DART)
    assert traj.info.source == "sim_dart:pos=0.002,opening=0.01"
    shadow = ScriptedExpert("ball14")
    shadow.reset(0)
    np.testing.assert_array_equal(traj.actions, [shadow.act(s) for s in traj.states])
    noise = executed - traj.actions
    assert np.all(noise[:, QUAT] == 0)
    assert np.std(noise[:, POS]) == pytest.approx(DART[0], rel=0.2)
    assert np.std(noise[:, OPENING]) == pytest.approx(DART[1], rel=0.25)
    assert abs(np.mean(noise[:, POS])) < 0.3 * DART[0]
    again, executed_again = dart_episode(0, DART)  # the noise is the seed's: the episode repeats
    np.testing.assert_array_equal(executed_again, executed)
    np.testing.assert_array_equal(again.states, traj.states)

    plain, executed_plain = dart_episode(0, None)
    assert plain.info.source == "sim"
    np.testing.assert_array_equal(executed_plain, plain.actions)


def test_dart_collection_writes_the_clean_labels_and_off_writes_the_plain_episode(tmp_path):
    off, on = tmp_path / "off", tmp_path / "on"
    assert collect(off, "--episodes=1", "--workers=1") == 0
    assert collect(on, "--episodes=1", "--workers=1", "--dart_noise=[0.002,0.01]") == 0
    for root, dart in ((off, None), (on, DART)):
        traj, _ = dart_episode(0, dart)
        frames = LeRobotDataset(REPO, root=root).hf_dataset.with_format("numpy")[:]
        np.testing.assert_array_equal(frames["observation.state"], traj.states.astype(np.float32))
        np.testing.assert_array_equal(frames["action"], traj.actions.astype(np.float32))
        assert [i.source for i in read_episode_infos(root)] == [traj.info.source]


def test_dart_noise_must_be_two_non_negative_stds(tmp_path, capsys):
    with pytest.raises(SystemExit):
        collect(tmp_path / "ds", "--dart_noise=[0.002,-1]")
    assert "dart_noise: each std must be finite and >= 0" in capsys.readouterr().err
