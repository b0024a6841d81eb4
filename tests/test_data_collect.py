"""``lerobot-chopsticks collect``: scripted expert in the MuJoCo sim -> LeRobotDataset."""

from __future__ import annotations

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
    return main(
        ["collect", "--task", "ball14", "--root", str(root), "--repo-id", REPO, "--no-progress", *flags]
    )


def test_two_workers_give_the_same_dataset_as_one_and_append_continues_the_seeds(tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    assert collect(one, "--episodes", "2", "--workers", "1") == 0
    assert collect(two, "--episodes", "2", "--workers", "2") == 0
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

    assert collect(one, "--episodes", "1", "--workers", "1", "--append") == 0
    appended = read_episode_infos(one)
    assert appended[:2] == infos and appended[2].seed > max(i.seed for i in infos)


def test_failures_are_counted_by_reason_and_nothing_is_written(tmp_path, capsys):
    root = tmp_path / "ds"
    # 30 steps are far too short to pick up the ball: every episode times out.
    assert collect(root, "--episodes", "2", "--max-attempts", "2", "--episode-length", "30") == 1
    captured = capsys.readouterr()
    assert "no valid trajectory" in captured.err
    assert "simulated 2 episodes (seeds from 0): kept 0, dropped 2 (2 timeout)" in captured.out
    assert not root.exists()


def test_an_env_that_cannot_start_stops_collection(tmp_path, capsys):
    root = tmp_path / "ds"
    assert collect(root, "--episodes", "1", "--workers", "1", "--actuation-noise", "-1") == 1
    assert "the simulation could not start" in capsys.readouterr().err
    assert not root.exists()


def test_video_adds_the_camera_stream_through_lerobots_encoder(tmp_path, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    root = tmp_path / "ds"
    size = ("--observation-width", "64", "--observation-height", "48")
    assert collect(root, "--episodes", "1", "--workers", "1", "--video", *size) == 0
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
    assert collect(root, "--overwrite", "--episodes", "2", "--max-attempts", "1", "--workers", "1") == 1
    assert files(root) == before
    err = capsys.readouterr().err
    assert f"{root} was left as it was" in err and str(partial_path(root)) in err
    assert [i.seed for i in read_episode_infos(partial_path(root))] == [0]
    assert not [p for p in tmp_path.iterdir() if ".staging-" in p.name]


def test_max_attempts_must_be_positive(tmp_path, capsys):
    assert collect(tmp_path / "ds", "--episodes", "1", "--max-attempts", "0") == 2
    assert "--max-attempts must be at least 1" in capsys.readouterr().err
