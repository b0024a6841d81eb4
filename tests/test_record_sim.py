"""LeRobot's own CLIs on the sim robot: lerobot-record with the pose-stream teleoperator fed by a
scripted file, lerobot-replay of the recorded episode, lerobot-teleoperate, and lerobot-rollout of
a policy trained (briefly) on the recording."""

import sys

import numpy as np
import pytest
import torch
from lerobot.configs import PreTrainedConfig
from lerobot.datasets import LeRobotDataset
from lerobot.policies import make_policy, make_policy_config, make_pre_post_processors
from lerobot.scripts import lerobot_record, lerobot_replay, lerobot_rollout, lerobot_teleoperate
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_chopsticks.cli import main as cli_main
from lerobot_chopsticks.data.features import ROBOT_TYPE, dataset_features
from lerobot_chopsticks.layout import ACTION_NAMES, FPS, OBJECT, POS, POSE, STATE_NAMES
from lerobot_chopsticks.policies.noise_bc.modeling_noise_bc import NoiseBCPolicy
from lerobot_chopsticks.robots.chopsticks.chopsticks import ChopsticksRobot
from lerobot_chopsticks.robots.chopsticks.config_chopsticks import ChopsticksRobotConfig
from lerobot_chopsticks.teleoperators.pose_stream.protocol import encode_message

pytestmark = pytest.mark.slow  # end-to-end runs, left out of the fast set (README)

SEED = 5
REPO_ID = "local/chopsticks_teleop"
# Noise and model error off: the sim is deterministic, so the replay differs from the recording
# only by the float32 rounding of the stored actions and states.
REPLAY_TOLERANCE = 1e-6  # m (positions), 1 (quaternion), rad (opening); measured: 3e-8


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


def robot_args(tmp_path) -> list[str]:
    return [
        "--robot.type=chopsticks",
        f"--robot.seed={SEED}",
        "--robot.model_error=0",
        "--robot.actuation_noise=0",
        f"--robot.calibration_dir={tmp_path / 'calibration'}",
    ]


def run_cli(monkeypatch, module, args: list[str]):
    monkeypatch.setattr(sys, "argv", [module.__name__, *args])
    module.main()


def scripted_pose_file(tmp_path, steps: int = 200):
    """A tracker log: from the robot's start pose, the tips move 4 cm forward and 2 cm up."""
    config = ChopsticksRobotConfig(
        seed=SEED, model_error=0, actuation_noise=0, calibration_dir=tmp_path / "calibration"
    )
    with ChopsticksRobot(config) as robot:
        obs = robot.get_observation()
    start = np.array([obs[name] for name in ACTION_NAMES])
    path = tmp_path / "tracker.jsonl"
    with path.open("wb") as f:
        for i in range(steps):
            pose = start.copy()
            pose[:3] += np.array([0.04, 0.0, 0.02]) * min(i / 100, 1.0)
            f.write(encode_message(pose, seq=i) + b"\n")
    return path


@pytest.fixture
def recorded(tmp_path, monkeypatch) -> LeRobotDataset:
    root = tmp_path / "dataset"
    args = [
        *robot_args(tmp_path),
        "--teleop.type=chopsticks_pose_stream",
        "--teleop.source=file",
        f"--teleop.path={scripted_pose_file(tmp_path)}",
        f"--teleop.calibration_dir={tmp_path / 'calibration'}",
        f"--dataset.repo_id={REPO_ID}",
        f"--dataset.root={root}",
        f"--dataset.fps={FPS}",
        "--dataset.single_task=pick up the cube",
        "--dataset.episode_time_s=0.3",
        "--dataset.num_episodes=1",
        "--dataset.reset_time_s=0",
        "--dataset.push_to_hub=false",
        "--dataset.no_stamp=true",
        "--play_sounds=false",
    ]
    run_cli(monkeypatch, lerobot_record, args)
    return LeRobotDataset(REPO_ID, root=root)


def comparable(features: dict) -> dict:
    defaults = {"timestamp", "frame_index", "episode_index", "index", "task_index"}
    return {
        key: (ft["dtype"], tuple(ft["shape"]), list(ft["names"]))
        for key, ft in features.items()
        if key not in defaults
    }


def test_record_writes_the_collectors_features_once_upgraded(recorded, capsys):
    """lerobot-record writes every feature of the collector but observation.environment_state
    (it folds all floats into observation.state); ``lerobot-chopsticks upgrade`` adds that."""
    expected = comparable(dataset_features())
    env_state = expected.pop(OBS_ENV_STATE)
    assert comparable(recorded.meta.features) == expected
    assert recorded.meta.fps == FPS and recorded.meta.robot_type == ROBOT_TYPE
    assert recorded.num_episodes == 1 and recorded.num_frames >= 5
    # The robot followed the stream: the tips moved forward.
    states = np.stack([np.asarray(s) for s in recorded.hf_dataset[OBS_STATE]])
    assert states[-1, 0] > states[0, 0] + 1e-3

    assert cli_main(["upgrade", f"--root={recorded.root}"]) == 0
    upgraded = LeRobotDataset(REPO_ID, root=recorded.root)
    assert comparable(upgraded.meta.features) == {**expected, OBS_ENV_STATE: env_state}
    np.testing.assert_array_equal(np.stack(upgraded.hf_dataset[OBS_ENV_STATE]), states[:, OBJECT])


def test_replay_reproduces_the_recorded_states(recorded, tmp_path, monkeypatch):
    replayed = []
    get_observation = ChopsticksRobot.get_observation

    def spy(self):
        obs = get_observation(self)
        replayed.append([obs[name] for name in recorded.meta.features[OBS_STATE]["names"]])
        return obs

    monkeypatch.setattr(ChopsticksRobot, "get_observation", spy)
    args = [
        *robot_args(tmp_path),
        f"--dataset.repo_id={REPO_ID}",
        f"--dataset.root={recorded.root}",
        "--dataset.episode=0",
        "--play_sounds=false",
    ]
    run_cli(monkeypatch, lerobot_replay, args)
    recorded_states = np.stack([np.asarray(s) for s in recorded.hf_dataset[OBS_STATE]])
    replayed = np.array(replayed)
    assert replayed.shape == recorded_states.shape
    np.testing.assert_allclose(replayed, recorded_states, rtol=0, atol=REPLAY_TOLERANCE)
    # Not trivially equal: the recorded actions moved the robot.
    actions = np.stack([np.asarray(a) for a in recorded.hf_dataset[ACTION]])
    assert np.ptp(actions[:, POSE][:, 0]) > 1e-3


def test_teleoperate_runs(tmp_path, monkeypatch):
    sent = []
    send_action = ChopsticksRobot.send_action
    monkeypatch.setattr(
        ChopsticksRobot, "send_action", lambda self, a: sent.append(a) or send_action(self, a)
    )
    args = [
        *robot_args(tmp_path),
        "--teleop.type=chopsticks_pose_stream",
        "--teleop.source=file",
        f"--teleop.path={scripted_pose_file(tmp_path)}",
        f"--teleop.calibration_dir={tmp_path / 'calibration'}",
        f"--fps={FPS}",
        "--teleop_time_s=1.0",  # >= 5 actions even on a loaded machine (3 came in 0.2 s)
    ]
    run_cli(monkeypatch, lerobot_teleoperate, args)
    assert len(sent) >= 5
    tip_x = ACTION_NAMES[0]
    assert sent[-1][tip_x] > sent[0][tip_x]


def train_briefly(dataset: LeRobotDataset, out_dir, steps: int = 3):
    """A noise_bc policy (object frame, so that the post-processor has work to do) fitted for a few
    steps on ``dataset``, saved the way lerobot-train saves it."""
    torch.manual_seed(0)
    config = make_policy_config("noise_bc", device="cpu", push_to_hub=False, frame="object")
    policy = make_policy(config, ds_meta=dataset.meta)
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    batch = preprocessor(next(iter(torch.utils.data.DataLoader(dataset, batch_size=len(dataset)))))
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    policy.train()
    for _ in range(steps):
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    for part in (policy, preprocessor, postprocessor):
        part.save_pretrained(out_dir)
    return out_dir


def test_rollout_runs_a_trained_policy_on_the_sim_robot(recorded, tmp_path, monkeypatch):
    """Every action lerobot-rollout sends is post(policy(pre(observation))) of the observation
    before it. (LeRobot 0.6.1's rollout passes the policy only the robot features named "*.pos" /
    "*.vel", which all of layout.py's names are.)"""
    policy_dir = train_briefly(recorded, tmp_path / "policy")
    observations, sent = [], []
    get_observation, send_action = ChopsticksRobot.get_observation, ChopsticksRobot.send_action
    monkeypatch.setattr(
        ChopsticksRobot,
        "get_observation",
        lambda self: observations.append(get_observation(self)) or observations[-1],
    )
    monkeypatch.setattr(
        ChopsticksRobot,
        "send_action",
        lambda self, a: sent.append((observations[-1], dict(a))) or send_action(self, a),
    )
    args = [
        *robot_args(tmp_path),
        "--strategy.type=base",
        f"--policy.path={policy_dir}",
        f"--fps={FPS}",
        "--duration=1.0",  # >= 5 actions even on a loaded machine (3 came in 0.2 s)
        "--return_to_initial_position=false",
        "--play_sounds=false",
    ]
    run_cli(monkeypatch, lerobot_rollout, args)
    assert len(sent) >= 5
    assert all(set(action) == set(ACTION_NAMES) for _, action in sent)

    config = PreTrainedConfig.from_pretrained(policy_dir)
    policy = NoiseBCPolicy.from_pretrained(policy_dir).eval()
    pre, post = make_pre_post_processors(config, pretrained_path=str(policy_dir))
    for observation, action in sent:
        state = torch.tensor([[observation[name] for name in STATE_NAMES]], dtype=torch.float32)
        with torch.no_grad():
            raw = policy.select_action(pre({OBS_STATE: state}))
            expected = post(raw.clone())[0].numpy()
        sent_values = np.array([action[name] for name in ACTION_NAMES])
        np.testing.assert_allclose(sent_values, expected, rtol=0, atol=1e-6)
        # Independently of the post-processor: the policy's target is relative to the object, and
        # the robot got it back in the robot frame (the current object position added).
        in_robot_frame = raw[0].clone()
        in_robot_frame[POS] += state[0, OBJECT]
        np.testing.assert_allclose(sent_values, in_robot_frame.numpy(), rtol=1e-6, atol=1e-6)
