"""The in-memory trainer (``lerobot-chopsticks train``): LeRobot's items, LeRobot's sampler, lerobot-train's weights."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets import EpisodeAwareSampler, LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_STATE
from policy_helpers import make_dataset
from safetensors.torch import load_file

from lerobot_chopsticks.frames import PolicyFrameProcessorStep
from lerobot_chopsticks.training.memory import InMemoryFrames, NotSupportedError, VectorisedEpisodeSampler

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
# History and chunk windows as ACT / Diffusion Policy ask for them (frames at 100 Hz).
DELTAS = {OBS_STATE: [-0.02, -0.01, 0.0], ACTION: [0.0, 0.01, 0.02, 0.05], "timestamp": [-0.01, 0.0]}


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("training") / "ds"
    make_dataset(root, n_episodes=5, length=40, environment_state=True)
    return root


def assert_same_item(found: dict, expected: dict, where: str) -> None:
    assert sorted(found) == sorted(expected), where
    for key, value in expected.items():
        if isinstance(value, torch.Tensor):
            assert found[key].dtype == value.dtype, f"{where} {key}"
            assert found[key].shape == value.shape, f"{where} {key}"
            assert torch.equal(found[key], value), f"{where} {key}"
        else:
            assert found[key] == value, f"{where} {key}"


@pytest.mark.parametrize("episodes", [None, [1, 3, 4]])
@pytest.mark.parametrize("delta_timestamps", [None, DELTAS])
def test_items_and_batches_equal_lerobot_datasets(dataset_root, episodes, delta_timestamps):
    dataset = LeRobotDataset(
        "test/chopsticks_synthetic", root=dataset_root, episodes=episodes, delta_timestamps=delta_timestamps
    )
    frames = InMemoryFrames(dataset)
    assert len(frames) == len(dataset)
    for i in range(len(dataset)):  # every frame, the windows at both episode ends and their pads
        assert_same_item(frames[i], dataset[i], f"frame {i}")
    if delta_timestamps:
        assert any(dataset[i][f"{ACTION}_is_pad"].any() for i in range(len(dataset)))
    rows = torch.randperm(len(dataset), generator=torch.Generator().manual_seed(0))[:32].tolist()
    expected = torch.utils.data.default_collate([dataset[i] for i in rows])
    found = frames.__getitems__(rows)
    assert_same_item(found, expected, "batch")
    if delta_timestamps:
        return  # the frame step is the chopsticks policies', which ask for no windows
    # The frame transform's input and output: the object-frame step sees the same batch.
    step = PolicyFrameProcessorStep(frame="object")
    from lerobot.processor.converters import batch_to_transition

    assert_same_item(
        step(batch_to_transition(found))["observation"],
        step(batch_to_transition(expected))["observation"],
        "object frame",
    )


@pytest.mark.parametrize("shuffle", [True, False])
@pytest.mark.parametrize("episodes", [None, [0, 2]])
def test_the_vectorised_sampler_yields_lerobots_order(shuffle, episodes):
    """Two epochs, a resumed one and dropped last frames: the same indices as LeRobot's own sampler
    (which this subclass overrides a private method of: a LeRobot upgrade that changes it fails here)."""
    starts, ends = [0, 7, 20, 21], [7, 20, 21, 40]
    to_relative = None if episodes is None else {i: i - 100 for i in range(40)}
    kwargs = dict(episode_indices_to_use=episodes, drop_n_last_frames=1, shuffle=shuffle, seed=5)
    ours = VectorisedEpisodeSampler(starts, ends, absolute_to_relative_idx=to_relative, **kwargs)
    theirs = EpisodeAwareSampler(starts, ends, absolute_to_relative_idx=to_relative, **kwargs)
    for _ in range(2):
        assert list(ours) == list(theirs)
    for sampler in (ours, theirs):
        sampler.load_state_dict({"epoch": 3, "start_index": 4})
    assert list(ours) == list(theirs)


def train_with(trainer, config: str, root: Path, out: Path, steps: int, extra: tuple[str, ...] = ()) -> Path:
    import draccus
    from lerobot.configs.train import TrainPipelineConfig

    args = [
        "--dataset.repo_id=test/chopsticks_synthetic",
        f"--dataset.root={root}",
        f"--output_dir={out}",
        f"--steps={steps}",
        "--batch_size=48",
        "--log_freq=5",
        *extra,
    ]
    trainer(
        draccus.parse(config_class=TrainPipelineConfig, config_path=CONFIGS / f"{config}.json", args=args)
    )
    return out / "checkpoints" / "last" / "pretrained_model"


@pytest.mark.parametrize(("config", "steps"), [("bc_objc_noise", 12), ("knn_objc", 5), ("act", 2)])
def test_trains_lerobot_trains_weights_bit_for_bit(dataset_root, tmp_path, config, steps):
    """Same config and seed: the same weights, processors and config files as lerobot-train's, over
    several epochs (12 steps of 48 frames of 200; the noise's draws interleave with the loader's)."""
    from lerobot.scripts import lerobot_train

    import lerobot_policy_chopsticks  # noqa: F401
    from lerobot_chopsticks.training.train import train

    ours = train_with(train, config, dataset_root, tmp_path / "ours", steps)
    theirs = train_with(lerobot_train.train, config, dataset_root, tmp_path / "theirs", steps)
    assert sorted(p.name for p in ours.iterdir()) == sorted(p.name for p in theirs.iterdir())
    for name in [p.name for p in theirs.iterdir() if p.suffix == ".safetensors"]:
        a, b = load_file(ours / name), load_file(theirs / name)
        assert sorted(a) == sorted(b), name
        for key in b:
            assert torch.equal(a[key], b[key]), f"{name}: {key}"
    for name in [p.name for p in theirs.iterdir() if p.suffix == ".json" and p.name != "train_config.json"]:
        assert (ours / name).read_text() == (theirs / name).read_text(), name
    a, b = (json.loads((p / "train_config.json").read_text()) for p in (ours, theirs))
    assert {k: v for k, v in a.items() if k != "output_dir"} == {
        k: v for k, v in b.items() if k != "output_dir"
    }
    state = ours.parent / "training_state"
    assert json.loads((state / "training_step.json").read_text())["step"] == steps


def test_the_checkpoint_runs_in_lerobots_evaluation(dataset_root, tmp_path):
    """What lerobot-eval --policy.path does with it: LeRobot's factory loads it and it acts."""
    from lerobot_chopsticks.envs import ChopsticksEnvConfig
    from lerobot_chopsticks.reproduce.evaluate import load_policy
    from lerobot_chopsticks.training.train import train

    checkpoint = train_with(train, "bc_objc_noise", dataset_root, tmp_path / "ours", 3)
    _, policy, pre, post = load_policy(ChopsticksEnvConfig(task="cube"), checkpoint)
    state = LeRobotDataset("test/chopsticks_synthetic", root=dataset_root)[0][OBS_STATE]
    action = post(policy.select_action(pre({OBS_STATE: state})))
    assert action.shape == (1, 8) and torch.isfinite(action).all()


def test_what_only_lerobot_train_does_is_refused_in_one_line(dataset_root, tmp_path, capsys, monkeypatch):
    from lerobot_chopsticks import cli

    monkeypatch.setattr(sys, "argv", sys.argv[:1])  # cli.main sets it for LeRobot's parser
    argv = [
        "train",
        f"--config_path={CONFIGS / 'bc_objc_noise.json'}",
        "--dataset.repo_id=test/chopsticks_synthetic",
        f"--dataset.root={dataset_root}",
        f"--output_dir={tmp_path / 'out'}",
        "--dataset.eval_split=0.2",
    ]
    with pytest.raises(SystemExit) as exit_info:
        cli.main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.strip() == (
        "lerobot-chopsticks train: error: lerobot-chopsticks train does not support "
        "--dataset.eval_split: use lerobot-train with the same flags"
    )
    assert not (tmp_path / "out").exists()


def test_datasets_with_images_are_refused(tmp_path):
    dataset = LeRobotDataset.create(
        "test/cam",
        100,
        {
            OBS_STATE: {"dtype": "float32", "shape": (11,), "names": None},
            "observation.images.top": {"dtype": "image", "shape": (4, 4, 3), "names": ["h", "w", "c"]},
        },
        root=tmp_path / "cam",
        use_videos=False,
    )
    dataset.add_frame(
        {
            OBS_STATE: np.zeros(11, np.float32),
            "observation.images.top": np.zeros((4, 4, 3), np.uint8),
            "task": "t",
        }
    )
    dataset.save_episode()
    dataset.finalize()
    with pytest.raises(NotSupportedError, match=r"observation\.images\.top"):
        InMemoryFrames(LeRobotDataset("test/cam", root=tmp_path / "cam"))
