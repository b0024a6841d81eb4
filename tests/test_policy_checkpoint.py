"""Corrupt checkpoints fail at load, naming the file (issue 32, item 6): k-NN buffers that disagree
(before: an IndexError from knn.py at the first action), a NaN state_std, an empty index."""

from __future__ import annotations

import pytest
import torch
from lerobot.policies.factory import make_policy, make_pre_post_processors
from policy_helpers import make_dataset, train_one_epoch
from safetensors.torch import load_file, save_file

from lerobot_chopsticks.policies.bc_knn_ensemble.configuration_bc_knn_ensemble import BCKnnEnsembleConfig
from lerobot_chopsticks.policies.bc_knn_ensemble.modeling_bc_knn_ensemble import BCKnnEnsemblePolicy
from lerobot_chopsticks.policies.common.checkpoint import CheckpointError
from lerobot_chopsticks.policies.knn.configuration_knn import KnnConfig
from lerobot_chopsticks.policies.knn.modeling_knn import KnnPolicy
from lerobot_chopsticks.policies.noise_bc.configuration_noise_bc import NoiseBCConfig
from lerobot_chopsticks.policies.noise_bc.modeling_noise_bc import NoiseBCPolicy


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("checkpoint") / "ds", n_episodes=2, length=40)


def saved(policy, dataset, directory):
    """``policy`` after one epoch, saved to ``directory``; its weights file."""
    pre, _ = make_pre_post_processors(policy.config)
    train_one_epoch(policy, pre, dataset, batch_size=16)
    policy.save_pretrained(directory)
    return directory / "model.safetensors"


def corrupt(weights, **changes) -> None:
    tensors = load_file(weights)
    for name, change in changes.items():
        tensors[name.replace("__", ".")] = change(tensors[name.replace("__", ".")])
    save_file(tensors, weights)


def test_knn_buffers_that_disagree_are_refused_at_load_naming_the_file(dataset, tmp_path):
    weights = saved(make_policy(KnnConfig(device="cpu"), ds_meta=dataset.meta), dataset, tmp_path)
    corrupt(weights, index__actions=lambda actions: actions[:5].clone())
    with pytest.raises(CheckpointError) as err:
        KnnPolicy.from_pretrained(tmp_path)
    assert str(err.value) == (
        f"{weights}: the k-NN index's buffers disagree (index.states 80 x 11, index.actions 5 x 8, "
        "index.frame_index 80, index.episode_index 80); expected one row per frame in each, "
        "11 state and 8 action values"
    )
    corrupt(weights, index__actions=lambda actions: actions[:0], index__states=lambda s: s[:0])
    corrupt(weights, index__frame_index=lambda f: f[:0], index__episode_index=lambda e: e[:0])
    with pytest.raises(CheckpointError, match="the k-NN index is empty"):
        KnnPolicy.from_pretrained(tmp_path)


def test_a_nan_state_std_is_refused_at_load_naming_the_file_and_dimension(dataset, tmp_path):
    config = NoiseBCConfig(device="cpu", hidden_dims=[8])
    weights = saved(make_policy(config, ds_meta=dataset.meta), dataset, tmp_path)
    corrupt(
        weights, network__state_std=lambda std: torch.cat([std[:2], torch.tensor([float("nan")]), std[3:]])
    )
    with pytest.raises(CheckpointError) as err:
        NoiseBCPolicy.from_pretrained(tmp_path)
    assert (
        str(err.value)
        == f"{weights}: network.state_std[tip_z.pos] is nan; the state statistics must be finite"
    )


def test_the_ensemble_checks_both_parts(dataset, tmp_path):
    config = BCKnnEnsembleConfig(device="cpu", alpha=0.1)
    weights = saved(make_policy(config, ds_meta=dataset.meta), dataset, tmp_path)
    BCKnnEnsemblePolicy.from_pretrained(tmp_path)  # a good checkpoint loads
    corrupt(weights, index__states=lambda states: states[:-1].clone())
    with pytest.raises(CheckpointError, match=r"index\.states 79 x 11, index\.actions 80 x 8"):
        BCKnnEnsemblePolicy.from_pretrained(tmp_path)
