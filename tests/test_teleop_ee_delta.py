"""Keyboard/gamepad EE deltas -> absolute pose targets, as a LeRobot processor and as teleoperators."""

import numpy as np
import pytest
from lerobot.configs import PipelineFeatureType
from lerobot.datasets import aggregate_pipeline_dataset_features, create_initial_features
from lerobot.processor import RobotProcessorPipeline
from lerobot.processor.converters import robot_action_observation_to_transition, transition_to_robot_action
from lerobot.teleoperators import make_teleoperator_from_config
from lerobot.teleoperators.utils import TeleopEvents

from lerobot_chopsticks.data.features import dataset_features
from lerobot_chopsticks.layout import (
    ACTION_NAMES,
    OBJECT_NAMES,
    OPENING,
    OPENING_RANGE,
    WORKSPACE_HIGH,
    action_hw_features,
    home_pose,
)
from lerobot_chopsticks.robots.chopsticks.config_chopsticks import SCENE_RESET
from lerobot_chopsticks.teleoperators.ee_delta.config_ee_delta import (
    ChopsticksGamepadTeleopConfig,
    ChopsticksKeyboardTeleopConfig,
)
from lerobot_chopsticks.teleoperators.ee_delta.delta_to_pose import DeltaToPoseTarget
from lerobot_chopsticks.teleoperators.ee_delta.ee_delta import (
    ChopsticksGamepadTeleop,
    ChopsticksKeyboardTeleop,
)

START = np.array([0.45, 0.0, 0.10, 1.0, 0.0, 0.0, 0.0, 0.1])


def delta(x=0.0, y=0.0, z=0.0, gripper=1.0) -> dict:
    return {"delta_x": x, "delta_y": y, "delta_z": z, "gripper": gripper}


def pose(action: dict) -> np.ndarray:
    return np.array([action[name] for name in ACTION_NAMES])


def pipeline(step: DeltaToPoseTarget) -> RobotProcessorPipeline:
    return RobotProcessorPipeline(
        steps=[step],
        to_transition=robot_action_observation_to_transition,
        to_output=transition_to_robot_action,
    )


def test_pipeline_starts_at_the_observed_pose_and_integrates():
    observation = dict(zip(ACTION_NAMES, START.tolist(), strict=True)) | {OBJECT_NAMES[0]: 0.5}
    to_pose = pipeline(DeltaToPoseTarget(step_m=0.001, opening_step=0.01))
    first = to_pose((delta(x=1.0, gripper=2.0), observation))
    assert set(first) == set(ACTION_NAMES)
    np.testing.assert_allclose(pose(first), START + np.array([0.001, 0, 0, 0, 0, 0, 0, 0.01]))
    moved = observation | {ACTION_NAMES[0]: 0.3}  # later observations do not re-anchor the target
    second = to_pose((delta(y=-0.5, z=1.0, gripper=0.0), moved))
    np.testing.assert_allclose(pose(second), START + np.array([0.001, -0.0005, 0.001, 0, 0, 0, 0, 0.0]))
    to_pose.reset()
    np.testing.assert_allclose(pose(to_pose((delta(), moved)))[0], 0.3)


def test_target_stays_in_the_workspace_and_opening_range():
    step = DeltaToPoseTarget(step_m=0.05, opening_step=0.1, start_pose=START.tolist())
    to_pose = pipeline(step)
    for _ in range(50):
        action = to_pose((delta(x=1.0, y=1.0, z=1.0, gripper=2.0), {}))
    np.testing.assert_allclose(pose(action)[:3], WORKSPACE_HIGH)
    assert pose(action)[OPENING] == OPENING_RANGE[1]
    np.testing.assert_array_equal(pose(action)[3:7], START[3:7])  # orientation kept


def test_missing_deltas_and_missing_start_are_errors():
    with pytest.raises(ValueError, match="delta_z"):
        pipeline(DeltaToPoseTarget(start_pose=START.tolist()))(({"delta_x": 0, "delta_y": 0}, {}))
    with pytest.raises(ValueError, match="start_pose"):
        pipeline(DeltaToPoseTarget())((delta(), {}))


def test_recorded_action_features_are_the_pose_whether_starting_from_deltas_or_pose():
    step_pipeline = pipeline(DeltaToPoseTarget())
    from_deltas = create_initial_features(action=dict.fromkeys(delta(), float))
    from_robot = create_initial_features(action=action_hw_features())
    for initial in (from_deltas, from_robot):
        features = aggregate_pipeline_dataset_features(step_pipeline, initial)
        assert features == {"action": dataset_features()["action"]}
    assert PipelineFeatureType.ACTION in step_pipeline.transform_features(from_deltas)


class FakeDevice:
    """Stands in for LeRobot's KeyboardEndEffectorTeleop / GamepadTeleop (no display, no gamepad)."""

    def __init__(self, actions, events):
        self.actions, self.events, self.is_connected = list(actions), list(events), False

    def connect(self):
        self.is_connected = True

    def get_action(self):
        return self.actions.pop(0)

    def get_teleop_events(self):
        return {TeleopEvents.RERECORD_EPISODE: self.events.pop(0)}

    def disconnect(self):
        self.is_connected = False


@pytest.mark.parametrize(
    ("config_class", "teleop_class"),
    [
        (ChopsticksKeyboardTeleopConfig, ChopsticksKeyboardTeleop),
        (ChopsticksGamepadTeleopConfig, ChopsticksGamepadTeleop),
    ],
)
def test_teleoperators_emit_pose_targets_from_home_and_reset_the_scene(
    tmp_path, monkeypatch, config_class, teleop_class
):
    teleop = make_teleoperator_from_config(config_class(calibration_dir=tmp_path, step_m=0.002))
    assert isinstance(teleop, teleop_class)
    device = FakeDevice([delta(x=1.0), delta(x=1.0), delta(z=-1.0)], [False, False, True])
    monkeypatch.setattr(teleop, "_make_device", lambda: device)
    teleop.connect()
    assert teleop.action_features == action_hw_features()
    first, second, reset = teleop.get_action(), teleop.get_action(), teleop.get_action()
    assert set(first) == set(ACTION_NAMES)
    np.testing.assert_allclose(pose(first), home_pose() + np.array([0.002, 0, 0, 0, 0, 0, 0, 0]))
    np.testing.assert_allclose(pose(second), home_pose() + np.array([0.004, 0, 0, 0, 0, 0, 0, 0]))
    assert reset[SCENE_RESET] is True
    np.testing.assert_allclose(pose(reset), home_pose())  # the target goes home with the scene
    teleop.disconnect()
    assert not device.is_connected and not teleop.is_connected
