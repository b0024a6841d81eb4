"""The ``chopsticks`` robot with the sim backend behaves like a LeRobot robot."""

import re

import numpy as np
import pytest
from lerobot.robots import make_robot_from_config
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_chopsticks.data.features import dataset_features
from lerobot_chopsticks.layout import (
    ACTION_NAMES,
    CAMERA,
    OBJECT,
    OPENING,
    POSE,
    STATE_NAMES,
    action_hw_features,
    observation_hw_features,
)
from lerobot_chopsticks.robots.chopsticks.chopsticks import ChopsticksRobot
from lerobot_chopsticks.robots.chopsticks.config_chopsticks import SCENE_RESET, ChopsticksRobotConfig


def make_robot(tmp_path, **overrides) -> ChopsticksRobot:
    config = ChopsticksRobotConfig(
        calibration_dir=tmp_path, model_error=0.0, actuation_noise=0.0, **overrides
    )
    return make_robot_from_config(config)


def state(robot) -> np.ndarray:
    obs = robot.get_observation()
    return np.array([obs[name] for name in STATE_NAMES])


def pose_action(values: np.ndarray) -> dict:
    return dict(zip(ACTION_NAMES, values.tolist(), strict=True))


def test_features_are_the_datasets_hardware_features(tmp_path):
    robot = make_robot(tmp_path)
    assert isinstance(robot, ChopsticksRobot)
    assert robot.observation_features == observation_hw_features()
    assert list(robot.observation_features) == list(STATE_NAMES)
    assert robot.action_features == action_hw_features()
    assert list(robot.action_features) == list(ACTION_NAMES)
    assert robot.cameras == {}


def test_one_observation_fills_the_state_and_the_environment_state_of_a_dataset_frame(tmp_path):
    """LeRobot's build_dataset_frame (lerobot-record's) takes both from the robot's observation."""
    from lerobot.utils.feature_utils import build_dataset_frame

    with make_robot(tmp_path) as robot:
        frame = build_dataset_frame(dataset_features(), robot.get_observation(), "observation")
    np.testing.assert_array_equal(frame["observation.environment_state"], frame["observation.state"][OBJECT])
    assert frame["observation.state"].shape == (11,)


def test_lerobot_connection_errors(tmp_path):
    robot = make_robot(tmp_path)
    action = pose_action(np.zeros(8))
    with pytest.raises(DeviceNotConnectedError):
        robot.send_action(action)
    with pytest.raises(DeviceNotConnectedError):
        robot.get_observation()
    with pytest.raises(DeviceNotConnectedError):
        robot.disconnect()
    robot.connect()
    with pytest.raises(DeviceAlreadyConnectedError):
        robot.connect()
    robot.disconnect()
    assert not robot.is_connected
    with pytest.raises(DeviceNotConnectedError):
        robot.send_action(action)


def test_observing_does_not_move_and_acting_tracks_the_target(tmp_path):
    with make_robot(tmp_path) as robot:
        start = state(robot)
        np.testing.assert_array_equal(state(robot), start)
        target = start[POSE].copy()
        target[2] += 0.02
        sent = robot.send_action(pose_action(target))
        assert sent == pose_action(target)
        assert not np.array_equal(state(robot), start)  # one control period of simulated time passed
        for _ in range(100):
            robot.send_action(pose_action(target))
        assert state(robot)[2] == pytest.approx(target[2], abs=2e-3)


def test_scene_reset_uses_the_next_seed(tmp_path):
    with make_robot(tmp_path, seed=3) as robot, make_robot(tmp_path, seed=4) as fresh:
        first = state(robot)
        for _ in range(5):
            robot.send_action(pose_action(first[POSE] + 0.01 * np.eye(8)[0]))
        assert robot.send_action({**pose_action(first[POSE]), SCENE_RESET: True}) == {}
        assert robot.scene_seed == 4
        np.testing.assert_array_equal(state(robot), state(fresh))
        assert not np.allclose(state(robot)[8:], first[8:])  # the object moved to a new place


def test_same_seed_same_scene_and_object_xy_override(tmp_path):
    with make_robot(tmp_path, seed=11) as a, make_robot(tmp_path, seed=11, object_xy=(0.5, 0.05)) as b:
        sa, sb = state(a), state(b)
    with make_robot(tmp_path, seed=11) as c:
        np.testing.assert_array_equal(state(c), sa)
    np.testing.assert_allclose(sb[8:10], [0.5, 0.05])
    assert not np.allclose(sa[8:10], [0.5, 0.05])


def test_lower_fps_advances_more_simulated_time_per_action(tmp_path):
    with make_robot(tmp_path, fps=50) as slow, make_robot(tmp_path) as fast:
        target = state(fast)[POSE] + 0.02 * np.eye(8)[1]
        slow.send_action(pose_action(target))
        fast.send_action(pose_action(target))
        fast.send_action(pose_action(target))
        np.testing.assert_array_equal(state(slow), state(fast))


def test_bad_actions_are_rejected_with_the_key_named(tmp_path):
    with make_robot(tmp_path) as robot:
        start = state(robot)
        action = pose_action(start[POSE])
        del action[ACTION_NAMES[OPENING]]
        with pytest.raises(ValueError, match=re.escape(f"missing ['{ACTION_NAMES[OPENING]}']")):
            robot.send_action(action)
        with pytest.raises(ValueError, match=r"unknown \['gripper'\]"):
            robot.send_action({**pose_action(start[POSE]), "gripper": 1.0})
        with pytest.raises(ValueError, match="non-finite"):
            robot.send_action({**pose_action(start[POSE]), ACTION_NAMES[0]: float("nan")})
        np.testing.assert_array_equal(state(robot), start)  # nothing moved
        # An observation sent back as an action (LeRobot's return-to-start) is a pose target;
        # the object position in it is ignored.
        sent = robot.send_action(dict(zip(STATE_NAMES, (start + 0.01).tolist(), strict=True)))
        assert sent == pose_action(start[POSE] + 0.01)
        np.testing.assert_allclose(state(robot)[OBJECT], start[OBJECT], atol=1e-4)


def test_config_validation():
    with pytest.raises(ValueError, match="divide"):
        ChopsticksRobotConfig(fps=30)


def test_camera_observation(tmp_path):
    with make_robot(tmp_path, camera="front", camera_width=32, camera_height=24) as robot:
        assert robot.observation_features == observation_hw_features((24, 32, 3))
        image = robot.get_observation()[CAMERA]
        assert image.shape == (24, 32, 3) and image.dtype == np.uint8 and image.std() > 0


def test_viewer_without_a_display_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    robot = make_robot(tmp_path, viewer=True)
    with pytest.raises(RuntimeError, match=re.escape("--robot.viewer=true needs a display")):
        robot.connect()
    assert not robot.is_connected
