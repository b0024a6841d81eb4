"""``--robot.episode_files=true``: the episodes a killed recording saved survive (issue 32, item 7).

One process records two datasets the way lerobot-record does (LeRobot's create / add_frame /
save_episode), LeRobot's default first, then with ``close_each_episode``; it saves two episodes of
each, is half-way through a third, and is killed with SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from lerobot.datasets import LeRobotDataset

RECORDER = """
import sys, time
from pathlib import Path
import numpy as np
from lerobot.datasets import LeRobotDataset
from lerobot_chopsticks.data.episode_files import close_each_episode

FEATURES = {"observation.state": {"dtype": "float32", "shape": (11,), "names": None},
            "action": {"dtype": "float32", "shape": (8,), "names": None}}

def record(root):
    dataset = LeRobotDataset.create("local/rec", 100, FEATURES, root=root, robot_type="chopsticks", use_videos=False)
    for episode in range(3):
        for frame in range(40):
            value = np.float32(episode * 1000 + frame)
            dataset.add_frame({"observation.state": np.full(11, value), "action": np.full(8, value), "task": "pick"})
        if episode < 2:
            dataset.save_episode()
    return dataset  # the third episode unsaved, the writers open

default = record(Path(sys.argv[1]) / "default")
close_each_episode()
episode_files = record(Path(sys.argv[1]) / "episode_files")
print("recording", flush=True)
time.sleep(600)
"""


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    work = tmp_path_factory.mktemp("killed")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    recorder = subprocess.Popen(
        [sys.executable, "-c", RECORDER, str(work)], stdout=subprocess.PIPE, text=True, env=env
    )
    assert recorder.stdout.readline() == "recording\n"
    recorder.send_signal(signal.SIGKILL)
    recorder.wait(timeout=60)
    return work


def test_lerobots_default_loses_every_saved_episode(killed):
    root = killed / "default"
    with pytest.raises(pa.ArrowInvalid, match="footer"):
        pq.read_table(root / "data/chunk-000/file-000.parquet")
    assert not (root / "meta/episodes").exists()
    assert '"total_episodes": 2' in (root / "meta/info.json").read_text()  # yet it counts them


def test_with_episode_files_the_saved_episodes_load(killed):
    dataset = LeRobotDataset("local/rec", root=killed / "episode_files")
    assert dataset.meta.total_episodes == 2 and len(dataset) == 80
    states = np.stack(dataset.hf_dataset["observation.state"])[:, 0]
    np.testing.assert_array_equal(states, np.r_[np.arange(40), 1000 + np.arange(40)])
    assert len(list((killed / "episode_files/data").glob("*/*.parquet"))) == 2  # a file per episode


def test_metadata_json_is_replaced_whole_or_not_at_all(tmp_path):
    """info.json and stats.json are written at every save: a writer that dies half-way leaves the
    previous file, and no temporary folder behind."""
    from lerobot_chopsticks.data.episode_files import _replacing

    def half_written(data, root):
        path = root / "meta/info.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(data[:5])
        raise OSError("killed")

    def whole(data, root):
        path = root / "meta/info.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(data)

    (tmp_path / "meta").mkdir()
    _replacing(whole, "meta/info.json")('{"total_episodes": 1}', tmp_path)
    with pytest.raises(OSError, match="killed"):
        _replacing(half_written, "meta/info.json")('{"total_episodes": 2}', tmp_path)
    assert (tmp_path / "meta/info.json").read_text() == '{"total_episodes": 1}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["meta"]
