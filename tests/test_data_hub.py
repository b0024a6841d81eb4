"""Features shared with lerobot-record, and --dataset.push_to_hub=true up to the network call."""

from __future__ import annotations

import pytest
from huggingface_hub import DatasetCard
from lerobot.datasets import aggregate_pipeline_dataset_features, create_initial_features
from lerobot.processor import make_default_processors
from lerobot.utils.feature_utils import combine_feature_dicts

from lerobot_chopsticks.cli import main
from lerobot_chopsticks.data.features import action_hw_features, dataset_features, observation_hw_features
from lerobot_chopsticks.data.raw import write_raw
from lerobot_chopsticks.data.synthetic import synthetic_trajectory
from lerobot_chopsticks.data.writer import task_string
from lerobot_chopsticks.layout import OBJECT, OBJECT_NAMES, STATE_NAMES, UNITS


@pytest.mark.parametrize("camera", [None, (48, 64, 3)])
def test_features_are_lerobot_records_for_the_robot_plus_the_environment_state(camera):
    teleop_action, _, robot_observation = make_default_processors()
    recorded = combine_feature_dicts(
        aggregate_pipeline_dataset_features(
            pipeline=teleop_action, initial_features=create_initial_features(action=action_hw_features())
        ),
        aggregate_pipeline_dataset_features(
            pipeline=robot_observation,
            initial_features=create_initial_features(observation=observation_hw_features(camera)),
        ),
    )
    features = dataset_features(camera)
    env_state = features.pop("observation.environment_state")
    assert features == recorded
    assert env_state == {"dtype": "float32", "shape": (3,), "names": list(OBJECT_NAMES)}
    assert recorded["observation.state"]["names"][OBJECT] == list(OBJECT_NAMES)


class FakeHfApi:
    calls: list[tuple[str, dict]] = []

    def __getattr__(self, name):
        def record(*args, **kwargs):
            FakeHfApi.calls.append((name, {"args": args, **kwargs}))

        return record


def test_push_to_hub_uploads_through_lerobot_with_a_card(tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    FakeHfApi.calls = []
    monkeypatch.setattr("lerobot.datasets.lerobot_dataset.HfApi", FakeHfApi)
    cards = []
    monkeypatch.setattr(DatasetCard, "push_to_hub", lambda card, **kw: cards.append((card, kw)))

    src = tmp_path / "raw"
    src.mkdir()
    write_raw(synthetic_trajectory(0, length=20), src / "a.npz", 100)
    root = tmp_path / "ds"
    repo = "tester/chopsticks_ball14"
    dataset = [f"--dataset.root={root}", f"--dataset.repo_id={repo}", "--dataset.push_to_hub=true"]
    assert main(["convert", f"--src={src}", *dataset, "--dataset.private=true"]) == 0

    calls = dict(FakeHfApi.calls)
    assert calls["create_repo"]["repo_id"] == repo and calls["create_repo"]["private"] is True
    assert calls["upload_folder"]["folder_path"] == root.resolve()
    assert calls["upload_folder"]["repo_type"] == "dataset"
    assert calls["create_tag"]["tag"] == "v3.0"
    ((card, kwargs),) = cards
    assert kwargs["repo_id"] == repo and kwargs["repo_type"] == "dataset"
    text = str(card)
    assert task_string("ball14") in text and "@inproceedings{ke2021grasping" in text
    assert all(name in text for name in STATE_NAMES) and UNITS[STATE_NAMES[0]] in text
    assert "`observation.environment_state`" in text
    assert "6-DOF arm with a pair of chopsticks" in text and "model_error_seed" in text
    assert "license: apache-2.0" in text and "chopsticks" in card.data.tags
