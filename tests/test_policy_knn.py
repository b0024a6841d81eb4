"""knn: distance, indexing in one pass, history at episode start and after reset, vote, save/load."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.datasets import LeRobotDataset
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.utils.constants import ACTION, OBS_STATE
from policy_helpers import make_dataset, train_one_epoch

from lerobot_chopsticks.frames import state_to_object_frame
from lerobot_chopsticks.layout import OBJECT, OPENING, POS, QUAT
from lerobot_chopsticks.policies.common.bc import rotation_difference
from lerobot_chopsticks.policies.common.knn import KnnIndex, pose_features
from lerobot_chopsticks.policies.common.settings import KnnSettings
from lerobot_chopsticks.policies.knn.configuration_knn import KnnConfig
from lerobot_chopsticks.policies.knn.modeling_knn import KnnPolicy


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("knn") / "ds", n_episodes=4, length=50)


@pytest.fixture(scope="module")
def trained(dataset):
    """An object-frame k-NN indexed by one epoch of training-mode forward passes."""
    cfg = KnnConfig(frame="object", k=3, device="cpu")
    policy = make_policy(cfg, ds_meta=dataset.meta)
    pre, post = make_pre_post_processors(cfg)
    train_one_epoch(policy, pre, dataset, batch_size=32)
    return policy, pre, post


def episode_frames(dataset: LeRobotDataset, episode: int) -> range:
    ep = dataset.meta.episodes[episode]
    return range(ep["dataset_from_index"], ep["dataset_to_index"])


def test_feature_distance_is_the_weighted_pose_difference():
    settings = KnnSettings(
        n_history=3, position_weight=7.0, rotation_weight=3.0, opening_weight=2.0, object_weight=5.0
    )
    a, b = torch.randn(2, 6, 3, 11, dtype=torch.float64).unbind(0)
    distance = torch.from_numpy(pose_features(a.numpy(), settings) - pose_features(b.numpy(), settings))
    distance = distance.square().sum(-1)
    expected = (
        7.0 * (a[..., POS] - b[..., POS]).square().sum(-1).sum(-1)
        + 3.0 * rotation_difference(a[..., QUAT], b[..., QUAT]).sum(-1)
        + 2.0 * (a[..., OPENING] - b[..., OPENING]).square().sum(-1)
        + 5.0 * (a[:, -1, OBJECT] - b[:, -1, OBJECT]).square().sum(-1)
    )
    torch.testing.assert_close(distance, expected, rtol=1e-4, atol=1e-5)


def test_one_epoch_indexes_every_frame_once(dataset, trained):
    policy, pre, _ = trained
    index = policy.index
    assert index.finalize()  # training queues; queries and saving merge the queue
    assert len(index) == dataset.num_frames
    assert torch.equal(index.frame_index, torch.arange(dataset.num_frames))
    states = torch.stack([dataset[i][OBS_STATE] for i in range(dataset.num_frames)])
    torch.testing.assert_close(index.states, state_to_object_frame(states))
    train_one_epoch(policy, pre, dataset, batch_size=50)  # a second epoch adds nothing
    assert not index.finalize()
    assert len(index) == dataset.num_frames


def test_histories_are_padded_like_lerobots_delta_indices(dataset, trained):
    policy = trained[0]
    policy.index.finalize()
    with_history = LeRobotDataset(
        dataset.repo_id, root=dataset.root, delta_timestamps={OBS_STATE: [-0.02, -0.01, 0.0]}
    )
    frames = [*episode_frames(dataset, 1)[:4], *episode_frames(dataset, 2)[-2:]]
    expected = torch.stack([state_to_object_frame(with_history[i][OBS_STATE]) for i in frames])
    histories = policy.index.states[policy.index.history_rows()[frames]]
    torch.testing.assert_close(histories, expected)


def test_replaying_demonstrations_returns_their_actions_across_resets(dataset, trained):
    """Stored state -> stored action, with the inference history padded at the start of each episode."""
    policy, pre, post = trained
    for episode in (2, 0):
        policy.reset()
        for i in episode_frames(dataset, episode):
            frame = dataset[i]
            action = post(policy.select_action(pre({OBS_STATE: frame[OBS_STATE]})))
            torch.testing.assert_close(action[0], frame[ACTION], rtol=0, atol=1e-6)


def test_save_then_load_gives_identical_actions(dataset, trained, tmp_path):
    policy, pre, post = trained
    for saved in (policy, pre, post):
        saved.save_pretrained(tmp_path)
    loaded = KnnPolicy.from_pretrained(tmp_path)
    pre2, post2 = make_pre_post_processors(loaded.config, pretrained_path=str(tmp_path))
    assert torch.equal(loaded.index.states, policy.index.states)
    assert torch.equal(loaded.index.episode_index, policy.index.episode_index)
    generator = torch.Generator().manual_seed(1)
    policy.reset()
    loaded.reset()
    for i in (3, 4, 5):
        state = dataset[i][OBS_STATE] + 0.01 * torch.randn(11, generator=generator)
        expected = post(policy.select_action(pre({OBS_STATE: state})))
        torch.testing.assert_close(
            post2(loaded.select_action(pre2({OBS_STATE: state}))), expected, rtol=0, atol=0
        )


def test_vote_weights_by_inverse_distance_and_aligns_quaternion_signs():
    index = KnnIndex(KnnSettings())
    q = torch.nn.functional.normalize(torch.tensor([0.9, 0.1, 0.3, 0.2]), dim=0)
    index.actions = torch.stack(
        [
            torch.cat([torch.tensor([0.0, 0.0, 0.0]), q, torch.tensor([0.1])]),
            torch.cat([torch.tensor([3.0, 0.0, 0.0]), -q, torch.tensor([0.4])]),
        ]
    )
    action = index.vote(np.array([[1.0, 2.0]]), np.array([[0, 1]]))[0]
    torch.testing.assert_close(action[POS], torch.tensor([1.0, 0.0, 0.0]))  # weights 2/3, 1/3
    torch.testing.assert_close(action[QUAT], q)
    torch.testing.assert_close(action[OPENING], torch.tensor(0.2))
    exact = index.vote(np.array([[0.0, 2.0]]), np.array([[1, 0]]))[0]
    torch.testing.assert_close(exact, index.actions[1])  # an exact match is returned as stored


def test_history_rows_of_an_incomplete_index_use_the_next_indexed_frame():
    index = KnnIndex(KnnSettings(n_history=3))
    index.add(
        torch.zeros(4, 11), torch.zeros(4, 8), torch.tensor([10, 11, 13, 14]), torch.tensor([1, 1, 1, 1])
    )
    index.finalize()
    # frame 13's history wants 11, 12 (missing -> 13), 13; frame 10 is the episode's first frame
    assert index.history_rows().tolist() == [[0, 0, 0], [0, 0, 1], [1, 2, 2], [2, 2, 3]]


def test_a_bad_indexed_state_is_located_by_frame_and_episode():
    index = KnnIndex(KnnSettings())
    states = torch.ones(3, 11)
    states[1, QUAT] = 0.0
    index.add(states, torch.zeros(3, 8), torch.tensor([4, 5, 6]), torch.tensor([2, 2, 2]))
    with pytest.raises(ValueError, match=r"frame 5 \(episode 2\)"):
        index.tree()


def test_an_empty_index_and_an_eval_loss_are_refused():
    with pytest.raises(RuntimeError, match="empty"):
        KnnIndex(KnnSettings()).query(np.zeros((1, 42)), k=3)
    features = {
        "input_features": {OBS_STATE: PolicyFeature(FeatureType.STATE, (11,))},
        "output_features": {ACTION: PolicyFeature(FeatureType.ACTION, (8,))},
    }
    policy = KnnPolicy(KnnConfig(device="cpu", **features)).eval()
    with pytest.raises(NotImplementedError, match="lerobot-eval"):
        policy.forward({OBS_STATE: torch.zeros(2, 11), ACTION: torch.zeros(2, 8)})
