"""``lerobot-chopsticks convert``: raw files -> LeRobotDataset, all or nothing."""

from __future__ import annotations

import json
import logging
import os
import socket
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from lerobot.datasets import LeRobotDataset

from lerobot_chopsticks.cli import main
from lerobot_chopsticks.data import writer
from lerobot_chopsticks.data.raw import write_raw
from lerobot_chopsticks.data.synthetic import synthetic_trajectory
from lerobot_chopsticks.data.writer import (
    STAGING_MARKER,
    read_episode_infos,
    restore_episode_infos,
    task_string,
    write_dataset,
)
from lerobot_chopsticks.layout import ACTION_NAMES, FPS, OBJECT, OBJECT_NAMES, QUAT, STATE_NAMES

REPO = "tester/chopsticks_ball14"


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


def make_raw(src: Path, seeds=(0, 1, 2), suffixes=(".npz", ".csv", ".parquet"), length=30, **info):
    src.mkdir(parents=True, exist_ok=True)
    trajs = []
    for seed, suffix in zip(seeds, suffixes, strict=True):
        traj = synthetic_trajectory(seed, length=length + seed)
        traj = replace(traj, info=replace(traj.info, **info))
        write_raw(traj, src / f"demo_{seed}{suffix}", FPS)
        trajs.append(traj)
    return trajs


OVERWRITE, APPEND, SKIP_INVALID = "--dataset.overwrite=true", "--dataset.append=true", "--skip_invalid=true"


def convert(src: Path, root: Path, *flags: str) -> int:
    return main(["convert", f"--src={src}", f"--dataset.root={root}", f"--dataset.repo_id={REPO}", *flags])


def no_leftovers(root: Path) -> bool:
    return not root.exists() and not [p for p in root.parent.iterdir() if ".staging-" in p.name]


def episode_arrays(ds: LeRobotDataset, episode: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ep = ds.meta.episodes[episode]
    rows = ds.hf_dataset.select(range(ep["dataset_from_index"], ep["dataset_to_index"]))
    return (
        np.stack(rows["observation.state"]),
        np.stack(rows["action"]),
        np.asarray(rows["timestamp"]),
    )


def test_round_trip_metadata_and_dataloader(tmp_path):
    trajs = make_raw(tmp_path / "raw")
    root = tmp_path / "ds"
    assert convert(tmp_path / "raw", root, "--task=ball14") == 0

    ds = LeRobotDataset(REPO, root=root)
    assert ds.meta.fps == FPS and ds.meta.robot_type == "chopsticks"
    assert ds.meta.features["observation.state"]["names"] == list(STATE_NAMES)
    assert ds.meta.features["action"]["names"] == list(ACTION_NAMES)
    assert tuple(ds.meta.features["observation.state"]["shape"]) == (11,)
    assert tuple(ds.meta.features["action"]["shape"]) == (8,)
    assert ds.meta.features["observation.environment_state"]["names"] == list(OBJECT_NAMES)
    assert tuple(ds.meta.features["observation.environment_state"]["shape"]) == (3,)
    assert list(ds.meta.tasks.index) == [task_string("ball14")]
    assert ds.meta.total_episodes == 3 and ds.meta.total_frames == sum(len(t) for t in trajs)
    for episode, traj in enumerate(trajs):  # files are converted in sorted order
        states, actions, timestamps = episode_arrays(ds, episode)
        np.testing.assert_allclose(states, traj.states, atol=1e-6)
        np.testing.assert_allclose(actions, traj.actions, atol=1e-6)
        np.testing.assert_allclose(timestamps, np.arange(len(traj)) / FPS, atol=1e-6)  # t0 removed
    infos = read_episode_infos(root)
    assert [i.trajectory_id for i in infos] == ["synthetic_0", "synthetic_1", "synthetic_2"]
    assert {i.object for i in infos} == {"ball14"} and [i.seed for i in infos] == [0, 1, 2]
    assert ds.meta.episodes[1]["seed"] == 1  # the extra columns are LeRobot episode metadata
    assert LeRobotDataset(REPO, root=root, episode_filter=lambda ep: ep["seed"] >= 1).num_episodes == 2
    stats = json.loads((root / "meta" / "stats.json").read_text())
    all_states = np.concatenate([t.states for t in trajs])
    np.testing.assert_allclose(stats["observation.state"]["mean"], all_states.mean(0), atol=1e-5)
    np.testing.assert_allclose(
        stats["observation.environment_state"]["mean"], all_states[:, OBJECT].mean(0), atol=1e-5
    )

    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=8, shuffle=True)))
    assert batch["observation.state"].shape == (8, 11) and batch["observation.state"].dtype == torch.float32
    assert batch["action"].shape == (8, 8)
    torch.testing.assert_close(batch["observation.environment_state"], batch["observation.state"][:, OBJECT])
    assert {"timestamp", "frame_index", "episode_index", "index", "task_index", "task"} <= set(batch)
    assert batch["task"][0] == task_string("ball14")


def _nan(src):
    make_raw(src, seeds=(9,), suffixes=(".csv",))
    path = src / "demo_9.csv"
    lines = path.read_text().splitlines()
    fields = lines[3].split(",")
    fields[2] = "nan"
    lines[3] = ",".join(fields)
    path.write_text("\n".join(lines))
    return path, f"row 2, field '{STATE_NAMES[1]}'"


def _stacked(src, states=None, actions=None):
    traj = synthetic_trajectory(9, length=20)
    path = src / "stacked.npz"
    np.savez(
        path,
        **{
            "observation.state": traj.states if states is None else states(traj),
            "action": traj.actions if actions is None else actions(traj),
            "timestamp": traj.timestamps,
        },
    )
    return path


def _wrong_dim(src):
    return _stacked(src, states=lambda t: t.states[:, :10]), "field 'observation.state'"


def _lengths(src):
    return _stacked(src, actions=lambda t: t.actions[:15]), "row 15, field 'action'"


def _edit(src, edit):
    traj = edit(synthetic_trajectory(9, length=20))
    path = src / "edited.parquet"
    write_raw(traj, path, FPS)
    return path


def _empty(src):
    path = src / "empty.csv"
    write_raw(synthetic_trajectory(9, length=3), path, FPS)
    path.write_text(path.read_text().splitlines()[0] + "\n")
    return path, "0 frame(s)"


def _one_frame(src):
    return _edit(
        src, lambda t: replace(t, states=t.states[:1], actions=t.actions[:1], timestamps=t.timestamps[:1])
    ), "1 frame(s)"


def _quat(src):
    def edit(t):
        t.actions[4, QUAT] *= 1.2
        return t

    return _edit(src, edit), f"row 4, field 'action.{ACTION_NAMES[QUAT.start]}'"


def _not_increasing(src):
    def edit(t):
        t.timestamps[8] = t.timestamps[6]
        return t

    return _edit(src, edit), "row 8, field 'timestamp'"


def _off_grid(src):
    def edit(t):
        t.timestamps[10:] += 0.005
        return t

    return _edit(src, edit), "row 10, field 'timestamp'"


def _duplicate(src):
    traj = synthetic_trajectory(0, length=20)  # same id as demo_0 written by make_raw
    path = src / "z_again.csv"  # sorted after demo_0: the second occurrence is reported
    write_raw(traj, path, FPS)
    return path, "duplicate trajectory id 'synthetic_0'"


def _missing(src):
    path = _stacked(src)
    arrays = dict(np.load(path))
    del arrays["timestamp"]
    np.savez(path, **arrays)
    return path, "field 'timestamp'"


def _truncated(src):
    path = src / "cut.npz"
    write_raw(synthetic_trajectory(9, length=200), path, FPS)
    path.write_bytes(path.read_bytes()[:1000])
    return path, "truncated"


def _mixed(src):
    return _edit(
        src, lambda t: replace(t, info=replace(t.info, trajectory_id="c1", object="cube"))
    ), "field 'object'"


INVALID = {
    "nan": _nan,
    "wrong_dimensionality": _wrong_dim,
    "different_lengths": _lengths,
    "empty": _empty,
    "one_frame": _one_frame,
    "quaternion_norm": _quat,
    "timestamps_not_increasing": _not_increasing,
    "timestamps_off_grid": _off_grid,
    "duplicate_id": _duplicate,
    "missing_array": _missing,
    "truncated_file": _truncated,
    "mixed_object": _mixed,
}


@pytest.mark.parametrize("case", INVALID)
def test_each_invalid_input_aborts_with_located_error_and_writes_nothing(tmp_path, capsys, case):
    src = tmp_path / "raw"
    make_raw(src, seeds=(0,), suffixes=(".npz",))
    bad_path, expected = INVALID[case](src)
    root = tmp_path / "out" / "ds"
    root.parent.mkdir()
    assert convert(src, root, "--task=ball14") == 1
    err = capsys.readouterr().err
    assert f"invalid: {bad_path}" in err and expected in err
    assert no_leftovers(root)


def test_skip_invalid_converts_the_rest_and_reports(tmp_path, capsys):
    src = tmp_path / "raw"
    trajs = make_raw(src, seeds=(0, 1), suffixes=(".npz", ".csv"))
    bad = [_quat(src)[0], _truncated(src)[0], _duplicate(src)[0]]
    root = tmp_path / "ds"
    assert convert(src, root, SKIP_INVALID) == 0  # object taken from the files
    err = capsys.readouterr().err
    assert all(f"invalid: {path}" in err for path in bad)
    assert [i.trajectory_id for i in read_episode_infos(root)] == [t.info.trajectory_id for t in trajs]


def test_existing_dataset_needs_overwrite_and_survives_a_failed_overwrite(tmp_path):
    make_raw(tmp_path / "a", seeds=(0,), suffixes=(".npz",))
    make_raw(tmp_path / "b", seeds=(5, 6), suffixes=(".csv", ".csv"))
    root = tmp_path / "ds"
    assert convert(tmp_path / "a", root) == 0
    before = sorted(p.read_bytes() for p in root.rglob("*.parquet"))
    assert convert(tmp_path / "b", root) == 1  # exists: refused
    _quat(tmp_path / "b")
    assert convert(tmp_path / "b", root, OVERWRITE) == 1  # invalid input: old dataset untouched
    assert sorted(p.read_bytes() for p in root.rglob("*.parquet")) == before
    assert convert(tmp_path / "b", root, OVERWRITE, SKIP_INVALID) == 0
    assert [i.seed for i in read_episode_infos(root)] == [5, 6]


def test_append_keeps_earlier_episodes(tmp_path):
    first = make_raw(tmp_path / "a", seeds=(0, 1), suffixes=(".npz", ".csv"))
    second = make_raw(tmp_path / "b", seeds=(2,), suffixes=(".parquet",))
    root = tmp_path / "ds"
    assert convert(tmp_path / "a", root) == 0
    old_files = {p.relative_to(root): p.read_bytes() for p in (root / "data").rglob("*.parquet")}
    assert convert(tmp_path / "b", root, APPEND) == 0
    assert convert(tmp_path / "b", root, APPEND) == 1  # the same trajectory again: duplicate id

    assert {
        p.relative_to(root): p.read_bytes()
        for p in (root / "data").rglob("*.parquet")
        if p.relative_to(root) in old_files
    } == old_files
    ds = LeRobotDataset(REPO, root=root)
    assert ds.meta.total_episodes == 3
    for episode, traj in enumerate(first + second):
        states, actions, _ = episode_arrays(ds, episode)
        np.testing.assert_allclose(states, traj.states, atol=1e-6)
        np.testing.assert_allclose(actions, traj.actions, atol=1e-6)
    assert [i.trajectory_id for i in read_episode_infos(root)] == [
        "synthetic_0",
        "synthetic_1",
        "synthetic_2",
    ]


def test_append_refuses_another_object(tmp_path, capsys):
    make_raw(tmp_path / "a", seeds=(0,), suffixes=(".npz",))
    make_raw(tmp_path / "b", seeds=(1,), suffixes=(".npz",), object="cube")
    root = tmp_path / "ds"
    assert convert(tmp_path / "a", root) == 0
    assert convert(tmp_path / "b", root, APPEND) == 1
    assert "cannot append object 'cube'" in capsys.readouterr().err
    assert LeRobotDataset(REPO, root=root).meta.total_episodes == 1


def test_failure_while_writing_leaves_nothing_behind(tmp_path):
    def trajectories():
        yield synthetic_trajectory(0, length=20)
        raise RuntimeError("simulated crash")

    root = tmp_path / "ds"
    with pytest.raises(RuntimeError):
        write_dataset(trajectories(), root, REPO, "ball14")
    assert no_leftovers(root)


def test_writer_output_equals_lerobots_plain_recording_path(tmp_path):
    """The writer (with its skip of the no-op image embedding) gives the same data and stats
    as plain LeRobotDataset.create / add_frame / save_episode / finalize."""
    from lerobot_chopsticks.data.features import dataset_features

    trajs = [synthetic_trajectory(s, length=25) for s in range(2)]
    write_dataset(trajs, tmp_path / "ours", REPO, "ball14")
    plain = LeRobotDataset.create(
        REPO, FPS, dataset_features(), root=tmp_path / "plain", robot_type="chopsticks", use_videos=False
    )
    for traj in trajs:
        for state, action in zip(
            traj.states.astype(np.float32), traj.actions.astype(np.float32), strict=True
        ):
            plain.add_frame(
                {
                    "observation.state": state,
                    "observation.environment_state": state[OBJECT],
                    "action": action,
                    "task": task_string("ball14"),
                }
            )
        plain.save_episode()
    plain.finalize()
    for rel in ("data/chunk-000/file-000.parquet",):
        assert pq.read_table(tmp_path / "ours" / rel).equals(pq.read_table(tmp_path / "plain" / rel))
    for rel in ("meta/stats.json", "meta/info.json"):
        assert json.loads((tmp_path / "ours" / rel).read_text()) == json.loads(
            (tmp_path / "plain" / rel).read_text()
        )


def record_like_lerobot_record(root: Path, trajs) -> np.ndarray:
    """A dataset as lerobot-record writes it for the robot: no environment_state, no metadata of ours."""
    from lerobot.datasets import aggregate_pipeline_dataset_features, create_initial_features
    from lerobot.processor import make_default_processors
    from lerobot.utils.feature_utils import combine_feature_dicts

    from lerobot_chopsticks.data.features import action_hw_features, observation_hw_features

    teleop_action, _, robot_observation = make_default_processors()
    features = combine_feature_dicts(
        aggregate_pipeline_dataset_features(
            pipeline=teleop_action, initial_features=create_initial_features(action=action_hw_features())
        ),
        aggregate_pipeline_dataset_features(
            pipeline=robot_observation,
            initial_features=create_initial_features(observation=observation_hw_features()),
        ),
    )
    recorded = LeRobotDataset.create(
        REPO, FPS, features, root=root, robot_type="chopsticks", use_videos=False
    )
    for traj in trajs:
        for state, action in zip(
            traj.states.astype(np.float32), traj.actions.astype(np.float32), strict=True
        ):
            recorded.add_frame({"observation.state": state, "action": action, "task": task_string("ball14")})
        recorded.save_episode()
    recorded.finalize()
    return np.concatenate([t.states for t in trajs]).astype(np.float32)


def test_append_to_a_recorded_dataset_is_refused_until_upgraded(tmp_path, capsys):
    """A dataset of lerobot-record (or of before environment_state) takes converted episodes once
    ``lerobot-chopsticks upgrade`` has added the key; before, the refusal names that command."""
    root = tmp_path / "recorded"
    states = record_like_lerobot_record(root, [synthetic_trajectory(7, length=15)])
    make_raw(tmp_path / "raw", seeds=(0,), suffixes=(".csv",))
    assert convert(tmp_path / "raw", root, APPEND) == 1
    assert f"lerobot-chopsticks upgrade --root={root.resolve()}" in capsys.readouterr().err

    assert main(["upgrade", f"--root={root}"]) == 0
    assert "added observation.environment_state" in capsys.readouterr().out
    upgraded = LeRobotDataset(REPO, root=root)
    env_states = np.stack(upgraded.hf_dataset["observation.environment_state"])
    np.testing.assert_array_equal(env_states, states[:, OBJECT])
    assert upgraded.meta.stats["observation.environment_state"]["max"].tolist() == (
        states[:, OBJECT].max(0).tolist()
    )
    assert main(["upgrade", f"--root={root}"]) == 0
    assert "already has" in capsys.readouterr().out

    assert convert(tmp_path / "raw", root, APPEND) == 0
    assert [(i.trajectory_id, i.object) for i in read_episode_infos(root)] == [
        ("episode_0", ""),
        ("synthetic_0", "ball14"),
    ]
    assert LeRobotDataset(REPO, root=root).meta.episodes[1]["trajectory_id"] == "synthetic_0"


def test_upgrade_gives_the_dataset_the_writer_writes(tmp_path):
    """Upgrading a dataset written without environment_state gives the data and statistics (of
    the dataset and of each episode) that writing it with the key gives."""
    trajs = [synthetic_trajectory(s, length=25) for s in range(2)]
    new, upgraded = tmp_path / "new", tmp_path / "upgraded"
    write_dataset(trajs, new, REPO, "ball14")
    record_like_lerobot_record(upgraded, trajs)
    assert main(["upgrade", f"--root={upgraded}"]) == 0

    def table(root, pattern):
        (path,) = sorted(root.glob(pattern))
        return pq.read_table(path)

    data_new, data_upgraded = table(new, "data/*/*.parquet"), table(upgraded, "data/*/*.parquet")
    assert data_upgraded.select(data_new.column_names).equals(data_new)
    episodes_new, episodes_upgraded = table(new, "meta/episodes/*/*"), table(upgraded, "meta/episodes/*/*")
    stats_columns = [c for c in episodes_new.column_names if c.startswith("stats/")]
    assert episodes_upgraded.select(stats_columns).equals(episodes_new.select(stats_columns))
    assert json.loads((upgraded / "meta/stats.json").read_text()) == json.loads(
        (new / "meta/stats.json").read_text()
    )


def _staging(root: Path, suffix: str, pid: int | None) -> Path:
    """A staging directory as write_dataset makes it, of process ``pid`` (no marker if None)."""
    path = root.parent / f".{root.name}.staging-{suffix}"
    (path / "dataset").mkdir(parents=True)
    if pid is not None:
        (path / STAGING_MARKER).write_text(json.dumps({"host": socket.gethostname(), "pid": pid}))
    return path


def test_stale_staging_of_a_killed_run_is_removed_others_are_reported(tmp_path, caplog):
    make_raw(tmp_path / "raw", seeds=(0,), suffixes=(".npz",))
    root = tmp_path / "ds"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True)
    stale = _staging(root, "killed", int(dead.stdout))
    live = _staging(root, "running", os.getpid())
    foreign = _staging(root, "foreign", None)
    with caplog.at_level(logging.WARNING):
        assert convert(tmp_path / "raw", root) == 0
    assert not stale.exists() and live.exists() and foreign.exists()
    assert f"removed {stale}" in caplog.text
    assert f"{live}: staging directory of a running process" in caplog.text
    assert f"{foreign}: not a staging directory of this project" in caplog.text


def test_a_run_killed_during_the_swap_gets_the_previous_dataset_back(tmp_path):
    make_raw(tmp_path / "a", seeds=(0,), suffixes=(".npz",))
    make_raw(tmp_path / "b", seeds=(1,), suffixes=(".npz",))
    root = tmp_path / "ds"
    assert convert(tmp_path / "a", root) == 0
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True)
    root.rename(_staging(root, "killed", int(dead.stdout)) / "previous")  # killed between the renames
    assert convert(tmp_path / "b", root, APPEND) == 0
    assert [i.seed for i in read_episode_infos(root)] == [0, 1]
    assert not [p for p in tmp_path.iterdir() if ".staging-" in p.name]


def test_a_root_that_is_a_file_is_one_line_naming_it(tmp_path, capsys):
    make_raw(tmp_path / "raw", seeds=(0,), suffixes=(".npz",))
    root = tmp_path / "ds"
    root.write_text("not a dataset")
    assert convert(tmp_path / "raw", root) == 1
    assert capsys.readouterr().err.splitlines() == [f"{root} is a file, not a dataset directory"]


def test_ctrl_c_while_writing_keeps_the_old_dataset_and_says_so(tmp_path, capsys, monkeypatch):
    make_raw(tmp_path / "a", seeds=(0,), suffixes=(".npz",))
    make_raw(tmp_path / "b", seeds=(1, 2), suffixes=(".npz", ".npz"))
    root = tmp_path / "ds"
    assert convert(tmp_path / "a", root) == 0
    before = sorted(p.read_bytes() for p in root.rglob("*") if p.is_file())
    save = writer._save_episode
    calls = []

    def interrupted_on_the_second_episode(*args):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        save(*args)

    monkeypatch.setattr(writer, "_save_episode", interrupted_on_the_second_episode)
    capsys.readouterr()
    assert convert(tmp_path / "b", root, OVERWRITE) == 130
    assert capsys.readouterr().err.splitlines() == [
        f"interrupted: {root} is as it was before this run; the unfinished new dataset was removed"
    ]
    assert sorted(p.read_bytes() for p in root.rglob("*") if p.is_file()) == before
    assert not [p for p in tmp_path.iterdir() if ".staging-" in p.name]


def test_a_split_loses_the_episode_metadata_and_gets_it_back(tmp_path):
    from lerobot.datasets.dataset_tools import split_dataset

    root = tmp_path / "ds"
    write_dataset([synthetic_trajectory(seed, length=20) for seed in range(4)], root, REPO, "ball14")
    infos = read_episode_infos(root)
    splits = split_dataset(
        LeRobotDataset(REPO, root=root), {"train": [0, 2], "val": [1, 3]}, tmp_path / "split"
    )
    train = tmp_path / "split" / "train"
    assert splits["train"].meta.total_episodes == 2
    assert read_episode_infos(train)[0].trajectory_id == "episode_0"  # LeRobot's split drops our columns
    restore_episode_infos(train, [infos[0], infos[2]])
    assert read_episode_infos(train) == [infos[0], infos[2]]


def test_symlinked_folders_are_followed_once_and_a_dangling_link_is_an_error(tmp_path, capsys, caplog):
    """Issue 32: a symlinked sub-folder of five demonstrations converted "1 trajectories", rc 0."""
    src, elsewhere = tmp_path / "raw", tmp_path / "elsewhere"
    make_raw(src, seeds=(0,), suffixes=(".npz",))
    make_raw(elsewhere, seeds=range(1, 6), suffixes=[".csv"] * 5)
    (src / "linked").symlink_to(elsewhere, target_is_directory=True)
    (elsewhere / "loop").symlink_to(src, target_is_directory=True)  # back up: searched once, ends
    root = tmp_path / "ds"
    with caplog.at_level(logging.WARNING):
        assert convert(src, root) == 0
    assert (
        f"{src}/linked/loop: the folder {src} again (through a symbolic link); searched once" in caplog.text
    )
    sources = [f"{src}/demo_0.npz"] + [f"{src}/linked/demo_{seed}.csv" for seed in range(1, 6)]
    assert [i.source for i in read_episode_infos(root)] == sources

    (elsewhere / "demo_6.npz").symlink_to(tmp_path / "moved.npz")
    capsys.readouterr()
    assert convert(src, root, OVERWRITE) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"{src}/linked/demo_6.npz: a symbolic link to {tmp_path}/moved.npz, which does not exist"
    ]
