"""The robot/object frame transform, its processor pair and the statistics of transformed states."""

from __future__ import annotations

import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.policies.factory import make_pre_post_processors
from lerobot.utils.constants import ACTION, OBS_STATE
from policy_helpers import make_dataset

from lerobot_chopsticks.frames import (
    action_from_object_frame,
    action_to_object_frame,
    current_object_position,
    make_frame_pre_post_processors,
    state_from_object_frame,
    state_to_object_frame,
)
from lerobot_chopsticks.layout import OBJECT, POS, STATE_NAMES
from lerobot_chopsticks.policies.common.stats import frame_state_stats, read_states
from lerobot_chopsticks.policies.noise_bc.configuration_noise_bc import NoiseBCConfig


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("frames") / "ds", n_episodes=3, length=40)


def config(frame: str) -> NoiseBCConfig:
    return NoiseBCConfig(
        frame=frame,
        device="cpu",
        input_features={OBS_STATE: PolicyFeature(FeatureType.STATE, (11,))},
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (8,))},
    )


def random_states(*shape: int) -> torch.Tensor:
    return torch.randn(*shape, 11, generator=torch.Generator().manual_seed(0))


def test_state_transform_is_invertible_and_moves_only_the_tip():
    states = random_states(5, 3)
    moved = state_to_object_frame(states)
    torch.testing.assert_close(moved[..., POS], states[..., POS] - states[..., OBJECT])
    torch.testing.assert_close(moved[..., 3:], states[..., 3:])  # orientation, opening, object
    torch.testing.assert_close(state_from_object_frame(moved), states)


def test_action_is_relative_to_the_current_object_position():
    history = random_states(4, 3)
    origin = current_object_position(history)
    torch.testing.assert_close(origin, history[:, -1, OBJECT])
    actions = torch.randn(4, 8)
    moved = action_to_object_frame(actions, origin)
    torch.testing.assert_close(moved[:, POS], actions[:, POS] - origin)
    torch.testing.assert_close(moved[:, 3:], actions[:, 3:])
    torch.testing.assert_close(action_from_object_frame(moved, origin), actions)


def test_preprocessor_transforms_state_and_action_postprocessor_restores_the_action():
    pre, post = make_frame_pre_post_processors(config("object"))
    state, action = random_states(6), torch.randn(6, 8)
    batch = pre({OBS_STATE: state, ACTION: action})
    torch.testing.assert_close(batch[OBS_STATE], state_to_object_frame(state))
    torch.testing.assert_close(batch[ACTION], action_to_object_frame(action, state[:, OBJECT]))
    torch.testing.assert_close(post(batch[ACTION]), action)


def test_robot_frame_passes_through():
    pre, post = make_frame_pre_post_processors(config("robot"))
    state, action = random_states(2), torch.randn(2, 8)
    batch = pre({OBS_STATE: state, ACTION: action})
    torch.testing.assert_close(batch[OBS_STATE], state)
    torch.testing.assert_close(post(batch[ACTION]), action)


def test_pair_is_relinked_after_loading(tmp_path):
    cfg = config("object")
    pre, post = make_frame_pre_post_processors(cfg)
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    pre, post = make_pre_post_processors(cfg, pretrained_path=str(tmp_path))
    state, action = random_states(1), torch.randn(1, 8)
    pre({OBS_STATE: state[0]})  # unbatched, as at inference
    torch.testing.assert_close(post(action_to_object_frame(action, state[:, OBJECT])), action)


def test_postprocessor_without_an_observation_fails_clearly():
    _, post = make_frame_pre_post_processors(config("object"))
    with pytest.raises(RuntimeError, match="pre-processor"):
        post(torch.zeros(1, 8))


def test_wrong_state_width_is_named():
    pre, _ = make_frame_pre_post_processors(config("object"))
    with pytest.raises(ValueError, match=r"observation\.state"):
        pre({OBS_STATE: torch.zeros(1, 7)})


def test_unknown_frame_is_rejected():
    with pytest.raises(ValueError, match="frame"):
        config("world")


def test_stats_are_those_of_the_transformed_states(dataset):
    states = read_states(dataset.meta)
    assert states.shape == (dataset.num_frames, 11)
    moved = state_to_object_frame(torch.from_numpy(states)).numpy()
    stats = frame_state_stats(dataset.meta, "object")
    np.testing.assert_allclose(stats["mean"], moved.mean(0), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(stats["std"], moved.std(0), rtol=1e-5, atol=1e-9)
    assert not np.allclose(stats["mean"][POS], dataset.meta.stats[OBS_STATE]["mean"][POS], atol=1e-3)
    robot = frame_state_stats(dataset.meta, "robot")
    np.testing.assert_allclose(robot["mean"], dataset.meta.stats[OBS_STATE]["mean"], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(robot["std"], dataset.meta.stats[OBS_STATE]["std"], rtol=1e-3)  # float32 there


def test_a_non_finite_state_is_located_by_file_frame_and_field(dataset, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(dataset.root, root)
    path = next((root / "data").glob("*/*.parquet"))
    table = pq.read_table(path)
    states = table[OBS_STATE].to_pylist()
    states[7][2] = float("nan")
    column = table.schema.get_field_index(OBS_STATE)
    pq.write_table(
        table.set_column(column, OBS_STATE, pa.array(states, table.schema.field(column).type)), path
    )
    meta = LeRobotDatasetMetadata(dataset.repo_id, root=root)
    with pytest.raises(
        ValueError, match=rf"{path.name}: frame 7 \(episode 0\): .*\[{STATE_NAMES[2]}\] is nan"
    ):
        frame_state_stats(meta, "object")
