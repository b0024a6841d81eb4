"""The real robot's backend (``chopsticks_follower``) against the servo-chain twin: LeRobot's bus and
dynamixel_sdk do their serial I/O on a pty, MuJoCo moves the joints (tests/twin/dynamixel.py)."""

from __future__ import annotations

import logging
import time

import numpy as np
import pytest
from lerobot.robots.config import RobotConfig
from lerobot.robots.utils import make_robot_from_config
from twin.dynamixel import HW_OVERHEATING, HW_OVERLOAD, DynamixelTwin

from lerobot_chopsticks.layout import ACTION_NAMES, OBJECT, STATE_NAMES
from lerobot_chopsticks.robots.chopsticks_follower.chopsticks_follower import JOINTS, ChopsticksFollower
from lerobot_chopsticks.robots.chopsticks_follower.config_chopsticks_follower import (
    ChopsticksFollowerConfig,
    DynamixelServo,
)

# An assembled arm's servos do not read half a turn at the joints' zero (the mounting decides).
MOUNTING = {"base_yaw": 1000, "shoulder_pitch": 2500, "elbow_pitch": 3100, "opening": 1800}
TICK = 2 * np.pi / 4096  # rad
ZERO_POSE = dict.fromkeys(JOINTS, 0.0)


@pytest.fixture
def twin():
    with DynamixelTwin(
        mounting_offsets=MOUNTING, env_kwargs={"model_error": 0, "actuation_noise": 0}
    ) as twin:
        yield twin


def calibrating_operator(monkeypatch, twin, pose=ZERO_POSE):
    """The person at the arm: puts the limp joints at ``pose`` when asked, then presses ENTER."""
    prompts = []

    def answer(prompt=""):
        prompts.append(prompt)
        twin.move_by_hand(pose)
        return "c"

    monkeypatch.setattr("builtins.input", answer)
    return prompts


@pytest.fixture
def robot(twin, tmp_path, monkeypatch):
    calibrating_operator(monkeypatch, twin)
    robot = ChopsticksFollower(ChopsticksFollowerConfig(port=twin.port, id="twin", calibration_dir=tmp_path))
    robot.connect()
    # From the zero pose of the calibration (the arm stretched out) to the home pose, by hand.
    robot.bus.disable_torque()
    twin.move_by_hand(dict(zip(JOINTS, [*twin.env._home_q, twin.env._home_opening], strict=True)))
    robot.bus.enable_torque()  # the servos hold where they are
    yield robot
    if robot.is_connected:
        robot.disconnect()


def pose_of(observation: dict) -> dict:
    return {name: observation[name] for name in ACTION_NAMES}


def run(robot, target: dict, seconds: float) -> None:
    """LeRobot's loop at 100 Hz: observe, act."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        robot.get_observation()
        robot.send_action(target)
        time.sleep(0.005)


def test_the_type_is_a_lerobot_robot_with_the_datasets_schema(twin, tmp_path):
    config = RobotConfig.get_choice_class("chopsticks_follower")(port=twin.port, calibration_dir=tmp_path)
    robot = make_robot_from_config(config)
    assert isinstance(robot, ChopsticksFollower)
    assert list(robot.observation_features) == list(STATE_NAMES)
    assert list(robot.action_features) == list(ACTION_NAMES)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"motors": {"base_yaw": DynamixelServo(1, "xm540-w270")}},
            "robot.motors must name one servo per joint",
        ),
        ({"max_joint_step": 0.0}, "robot.max_joint_step must be > 0 rad"),
    ],
)
def test_bad_config_values_are_named(changes, message):
    with pytest.raises(ValueError, match=message):
        ChopsticksFollowerConfig(port="/dev/null", **changes)


def test_calibration_in_the_zero_pose_makes_the_angles_the_joints(twin, tmp_path, monkeypatch):
    prompts = calibrating_operator(monkeypatch, twin)
    robot = ChopsticksFollower(ChopsticksFollowerConfig(port=twin.port, id="twin", calibration_dir=tmp_path))
    robot.connect()
    try:
        assert "zero angle" in prompts[-1]
        assert robot.is_calibrated and (tmp_path / "twin.json").is_file()
        robot.bus.disable_torque()
        pose = {
            "base_yaw": 0.4,
            "shoulder_pitch": -0.6,
            "elbow_pitch": 1.2,
            "wrist_roll": -1.0,
            "opening": 0.2,
        }
        twin.move_by_hand(pose)
        angles = dict(
            zip(JOINTS, robot.angles(robot.bus.sync_read("Present_Position", normalize=False)), strict=True)
        )
        for joint, angle in twin.joint_angles().items():
            assert angles[joint] == pytest.approx(angle, abs=TICK), joint
        # The servos' own position limits are the MJCF's joint ranges.
        low, high = robot.kinematics.lower[2], robot.kinematics.upper[2]
        limits = [twin.servo("elbow_pitch").get(f) for f in ("Min_Position_Limit", "Max_Position_Limit")]
        assert limits == [2047 + round(low / TICK), 2047 + round(high / TICK)]
    finally:
        robot.disconnect()
    # A second connection finds the servos calibrated: no question asked.
    prompts.clear()
    robot = ChopsticksFollower(ChopsticksFollowerConfig(port=twin.port, id="twin", calibration_dir=tmp_path))
    robot.connect()
    robot.disconnect()
    assert prompts == []


def test_the_observation_is_the_simulations_state_of_the_same_joints(robot, twin):
    observation = robot.get_observation()
    sim_state = twin.env.state  # the same kinematics over the twin's exact joint angles
    state = np.array([observation[name] for name in STATE_NAMES])
    np.testing.assert_allclose(state[:8], sim_state[:8], atol=1e-3)  # a tick at the joints: < 1 mm
    assert np.isnan(state[OBJECT]).all()  # no tracking configured: unknown, never made up


def test_a_target_pose_is_reached_through_the_same_ik(robot, twin):
    start = pose_of(robot.get_observation())
    target = {**start, "tip_x.pos": start["tip_x.pos"] - 0.06, "tip_z.pos": start["tip_z.pos"] - 0.05}
    target["opening.pos"] = 0.15
    run(robot, target, 2.0)
    reached = pose_of(robot.get_observation())
    for name in ("tip_x.pos", "tip_y.pos", "tip_z.pos", "opening.pos"):
        assert reached[name] == pytest.approx(target[name], abs=0.003), name


def test_a_far_target_is_cut_to_max_joint_step_per_action(robot, twin):
    observation = robot.get_observation()
    present = robot.angles(robot.bus.sync_read("Present_Position", normalize=False))
    far = {**pose_of(observation), "tip_y.pos": observation["tip_y.pos"] + 0.2}
    applied = robot.send_action(far)
    goal = robot.angles({j: twin.servo(j).get("Goal_Position") for j in JOINTS})
    assert np.abs(goal - present).max() <= robot.config.max_joint_step + TICK
    assert applied["tip_y.pos"] < far["tip_y.pos"] - 0.05  # the pose actually sent, not the wish


def test_without_actions_the_arm_holds_where_it_is(robot, twin, caplog):
    start = pose_of(robot.get_observation())
    target = {**start, "tip_z.pos": start["tip_z.pos"] + 0.03}
    run(robot, target, 0.3)  # stopped half way
    before = np.array(list(twin.joint_angles().values()))
    time.sleep(0.5)
    after = np.array(list(twin.joint_angles().values()))
    assert np.abs(after - before).max() < robot.config.max_joint_step + 0.01
    with caplog.at_level(logging.WARNING):
        robot.send_action(target)
    assert "held for" in caplog.text


def test_disconnect_turns_the_torque_off(robot, twin):
    assert all(twin.servo(j).get("Torque_Enable") == 1 for j in JOINTS)
    robot.disconnect()
    assert all(twin.servo(j).get("Torque_Enable") == 0 for j in JOINTS)


def fault_raised(robot) -> str:
    with pytest.raises(RuntimeError) as raised:
        for _ in range(60):  # the hardware errors are read every FAULT_CHECK_EVERY actions
            robot.get_observation()
            robot.send_action(pose_of(robot.get_observation()))
    return str(raised.value)


def torque_of(twin, joints=JOINTS) -> list[int]:
    return [twin.servo(j).get("Torque_Enable") for j in joints]


def test_a_silent_servo_is_named_and_the_others_lose_torque(robot, twin):
    twin.silence("elbow_pitch")
    message = fault_raised(robot)
    assert "servo 'elbow_pitch' (id 3, xm430-w350): no valid answer" in message
    assert "torque may still be on for ['elbow_pitch']" in message
    assert torque_of(twin, [j for j in JOINTS if j != "elbow_pitch"]) == [0] * 6


def test_corrupt_status_packets_are_retried_once_then_named(robot, twin):
    twin.corrupt_next_status("wrist_yaw", count=1)
    robot.get_observation()  # one bad checksum: the read is retried
    twin.corrupt_next_status("wrist_yaw", count=100)
    message = fault_raised(robot)
    assert "servo 'wrist_yaw' (id 5, xl430-w250): no valid answer" in message
    assert "Incorrect status packet" in message


@pytest.mark.parametrize(("bits", "named"), [(HW_OVERHEATING, "overheating"), (HW_OVERLOAD, "overloaded")])
def test_a_servo_error_bit_is_named_and_torque_goes_off(robot, twin, bits, named):
    twin.set_hardware_error("wrist_pitch", bits)
    message = fault_raised(robot)
    assert f"servo 'wrist_pitch' (id 4, xm430-w350): {named}" in message
    assert "torque is off" in message
    assert torque_of(twin) == [0] * 7


def test_a_vanished_port_is_one_clear_error(robot, twin):
    twin.vanish_port()
    message = fault_raised(robot)
    assert f"the serial port {twin.port} is gone" in message
    robot.disconnect()  # closes what is left, no error
    assert not robot.is_connected


@pytest.mark.slow  # LeRobot's baud-rate search: a broadcast ping per rate and servo (~40 s)
def test_lerobot_setup_motors_gives_factory_fresh_servos_their_ids(tmp_path, monkeypatch):
    """All seven servos new (ID 1 at 57 600 bps); the operator connects one at a time when asked."""
    import re
    import sys

    from lerobot.scripts import lerobot_setup_motors

    fresh = {joint: {"ID": 1, "Baud_Rate": 1} for joint in JOINTS}
    with DynamixelTwin(registers=fresh, env_kwargs={"model_error": 0, "actuation_noise": 0}) as twin:

        def connect_only(prompt=""):
            joint = re.search(r"'(\w+)' servo only", prompt).group(1)
            for other in JOINTS:
                twin.silence(other, other != joint)
            return ""

        monkeypatch.setattr("builtins.input", connect_only)
        args = [
            "--robot.type=chopsticks_follower",
            f"--robot.port={twin.port}",
            f"--robot.calibration_dir={tmp_path}",
        ]
        monkeypatch.setattr(sys, "argv", ["lerobot-setup-motors", *args])
        lerobot_setup_motors.main()
        for joint in JOINTS:
            twin.silence(joint, False)
        servos = ChopsticksFollowerConfig(port=twin.port).motors
        assert {j: (twin.servo(j).id, twin.servo(j).baudrate) for j in JOINTS} == {
            j: (servos[j].id, 1_000_000) for j in JOINTS
        }
        bus = ChopsticksFollower(ChopsticksFollowerConfig(port=twin.port, calibration_dir=tmp_path)).bus
        bus.connect()  # LeRobot's handshake: every servo answers with its model number
        bus.port_handler.closePort()


def test_a_non_finite_action_moves_nothing_and_says_when_the_object_is_not_tracked(robot, twin):
    observation = robot.get_observation()
    goals = [twin.servo(j).get("Goal_Position") for j in JOINTS]
    action = {**pose_of(observation), "tip_x.pos": float("nan")}
    with pytest.raises(ValueError, match=r"non-finite values in \['tip_x.pos'\]; nothing moved$"):
        robot.send_action(action)
    robot._object_lost = True  # as after get_observation found the tracked body stale
    with pytest.raises(ValueError, match=r"nothing moved \(the object 'object' is not tracked"):
        robot.send_action(action)
    assert [twin.servo(j).get("Goal_Position") for j in JOINTS] == goals
