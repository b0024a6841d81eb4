"""The pose-stream protocol and teleoperator: valid messages are followed, malformed ones rejected."""

import json
import logging
import socket
import time

import numpy as np
import pytest
from lerobot.teleoperators import make_teleoperator_from_config
from lerobot.utils.errors import DeviceNotConnectedError

from lerobot_chopsticks.layout import ACTION_NAMES
from lerobot_chopsticks.robots.chopsticks.chopsticks import ChopsticksRobot
from lerobot_chopsticks.robots.chopsticks.config_chopsticks import SCENE_RESET, ChopsticksRobotConfig
from lerobot_chopsticks.teleoperators.pose_stream.config_pose_stream import PoseStreamTeleopConfig
from lerobot_chopsticks.teleoperators.pose_stream.pose_stream import (
    LOGGED_REJECTIONS,
    MAX_MESSAGES,
    SEQ_RESTART_GAP,
    PoseStreamTeleop,
)
from lerobot_chopsticks.teleoperators.pose_stream.protocol import (
    MAX_MESSAGE_BYTES,
    MAX_SEQ,
    StreamMessageError,
    encode_message,
    parse_message,
)

POSE = np.array([0.45, 0.02, 0.10, 1.0, 0.0, 0.0, 0.0, 0.1])
OTHER = np.array([0.46, -0.01, 0.11, 0.0, 0.0, 1.0, 0.0, 0.2])
# Messages under MAX_MESSAGE_BYTES that used to raise OverflowError and RecursionError.
HUGE_INT = b'{"pose": [1' + b"0" * 400 + b", 0, 0.1, 1, 0, 0, 0, 0.1]}"
DEEP = b"[" * 4000


def test_parse_normalises_and_canonicalises_the_quaternion():
    raw = json.dumps({"seq": 3, "pose": [0.4, 0.0, 0.1, -0.6, 0.0, -0.8, 0.0005, 0.1]})
    message = parse_message(raw)
    assert message.seq == 3 and not message.reset
    q = message.pose[3:7]
    assert q[0] > 0 and np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(q, [0.6, 0.0, 0.8, -0.0005], atol=1e-3)


def test_encode_parse_round_trip():
    message = parse_message(encode_message(POSE, seq=7))
    assert message.seq == 7
    np.testing.assert_array_equal(message.pose, POSE)
    reset = parse_message(encode_message(reset=True))
    assert reset.reset and reset.pose is None and reset.seq is None


@pytest.mark.parametrize(
    ("raw", "match"),
    [
        (b"{not json", "not JSON"),
        (b"\xff\xfe", "not UTF-8"),
        (b"[1, 2, 3]", "JSON object"),
        (b'{"pose": [0.4, 0, 0.1, 1, 0, 0, 0, 0.1], "poes": 1}', r"unknown field.*poes"),
        (b'{"pose": [0.4, 0, 0.1, 1, 0, 0, 0]}', r"'pose' must be a list of 8 numbers, got 7 values"),
        (b'{"pose": "0.4 0 0.1 1 0 0 0 0.1"}', r"'pose' must be a list of 8 numbers, got str"),
        (b'{"pose": [0.4, 0, "x", 1, 0, 0, 0, 0.1]}', r"'pose'\[2\] must be a number"),
        (b'{"pose": [0.4, 0, true, 1, 0, 0, 0, 0.1]}', r"'pose'\[2\] must be a number"),
        (b'{"pose": [0.4, NaN, 0.1, 1, 0, 0, 0, 0.1]}', r"'pose'\[1\] is not finite"),
        (b'{"pose": [0.4, 0, 0.1, 1, 0, 0, 0, Infinity]}', r"'pose'\[7\] is not finite"),
        (b'{"pose": [0.4, 0, 0.1, 1, 0, 0, 0.1, 0.1]}', "unit quaternion, norm is 1.00499"),
        (b'{"pose": [0.4, 0, 0.1, 0, 0, 0, 0, 0.1]}', "unit quaternion, norm is 0"),
        (b'{"seq": 1}', "exactly one of"),
        (b'{"pose": [0.4, 0, 0.1, 1, 0, 0, 0, 0.1], "reset": true}', "exactly one of"),
        (b'{"reset": false}', "'reset' must be true"),
        (b'{"seq": -1, "reset": true}', "'seq' must be an integer from 0 to"),
        (b'{"seq": 1.5, "reset": true}', "'seq' must be an integer from 0 to"),
        (b'{"seq": true, "reset": true}', "'seq' must be an integer from 0 to"),
        (f'{{"seq": {MAX_SEQ + 1}, "reset": true}}'.encode(), "'seq' must be an integer from 0 to"),
        (b'{"seq": 1' + b"0" * 400 + b', "reset": true}', r"'seq' must be .*\(401 characters\)"),
        (HUGE_INT, r"'pose'\[0\] is out of range: 1000.*\(401 characters\)"),
        (DEEP, "cannot be decoded.*RecursionError"),
        (b" " * (MAX_MESSAGE_BYTES + 1), "more than"),
    ],
)
def test_malformed_messages_are_rejected_naming_the_problem(raw, match):
    with pytest.raises(StreamMessageError, match=match):
        parse_message(raw)


def _file_teleop(tmp_path, lines: list[bytes | str], **kwargs) -> PoseStreamTeleop:
    path = tmp_path / "poses.jsonl"
    path.write_bytes(b"".join((line.encode() if isinstance(line, str) else line) + b"\n" for line in lines))
    config = PoseStreamTeleopConfig(source="file", path=path, calibration_dir=tmp_path, **kwargs)
    return make_teleoperator_from_config(config)


def _pose(action: dict) -> np.ndarray:
    return np.array([action[name] for name in ACTION_NAMES])


def test_file_stream_keeps_the_last_good_target_across_bad_lines_and_eof(tmp_path):
    teleop = _file_teleop(
        tmp_path,
        [
            encode_message(POSE, seq=1),
            "",
            '{"pose": [1, 2]}',
            encode_message(OTHER, seq=1),
            encode_message(OTHER, seq=2),
        ],
    )
    assert isinstance(teleop, PoseStreamTeleop)
    with pytest.raises(DeviceNotConnectedError):
        teleop.get_action()
    teleop.connect()
    actions = [teleop.get_action() for _ in range(5)]
    assert all(set(a) == set(ACTION_NAMES) for a in actions)
    np.testing.assert_array_equal(_pose(actions[0]), POSE)
    # line 3 is malformed, line 4 repeats seq 1 (stale): both rejected, the target stays.
    np.testing.assert_array_equal(_pose(actions[1]), POSE)
    np.testing.assert_array_equal(_pose(actions[2]), POSE)
    assert teleop.rejected == 2
    assert "poses.jsonl line 4" in teleop.last_error and "stale" in teleop.last_error
    np.testing.assert_array_equal(_pose(actions[3]), [0.46, -0.01, 0.11, 0.0, 0.0, 1.0, 0.0, 0.2])
    np.testing.assert_array_equal(_pose(actions[4]), _pose(actions[3]))  # end of file: hold
    teleop.disconnect()


def test_reset_message_sets_the_scene_reset_key_once(tmp_path):
    teleop = _file_teleop(tmp_path, [encode_message(POSE), encode_message(reset=True), encode_message(OTHER)])
    teleop.connect()
    first, reset, after = teleop.get_action(), teleop.get_action(), teleop.get_action()
    assert SCENE_RESET not in first and SCENE_RESET not in after
    assert reset[SCENE_RESET] is True
    np.testing.assert_array_equal(_pose(reset), POSE)


def test_a_stream_without_any_valid_pose_fails_clearly(tmp_path):
    teleop = _file_teleop(tmp_path, ['{"pose": []}', "oops"])
    teleop.connect()
    with pytest.raises(TimeoutError, match=r"no valid pose.*2 messages rejected.*line 2"):
        teleop.get_action()


def test_missing_file_is_reported(tmp_path):
    config = PoseStreamTeleopConfig(source="file", path=tmp_path / "absent.jsonl", calibration_dir=tmp_path)
    with pytest.raises(FileNotFoundError, match=r"absent\.jsonl"):
        PoseStreamTeleop(config).connect()


def test_config_validation(tmp_path):
    with pytest.raises(ValueError, match="source"):
        PoseStreamTeleopConfig(source="serial")
    with pytest.raises(ValueError, match=r"teleop\.path"):
        PoseStreamTeleopConfig(source="file")


def test_udp_stream_follows_the_latest_datagram_and_rejects_bad_ones(tmp_path):
    teleop = PoseStreamTeleop(
        PoseStreamTeleopConfig(port=0, calibration_dir=tmp_path, first_pose_timeout_s=2)
    )
    teleop.connect()
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        address = teleop.source.address

        def send(*messages: bytes) -> None:
            for m in messages:
                sender.sendto(m, address)
            time.sleep(0.05)  # loopback delivery

        send(encode_message(POSE, seq=10))
        np.testing.assert_array_equal(_pose(teleop.get_action()), POSE)
        send(b'{"pose": [0.4, 0, 0.1, 2, 0, 0, 0, 0.1], "seq": 11}', encode_message(OTHER, seq=9))
        np.testing.assert_array_equal(_pose(teleop.get_action()), POSE)
        assert teleop.rejected == 2 and "datagram 3" in teleop.last_error
        send(encode_message(OTHER, seq=12), encode_message(POSE, seq=13))
        np.testing.assert_array_equal(_pose(teleop.get_action()), POSE)  # the latest of the two
    finally:
        sender.close()
        teleop.disconnect()


def test_udp_without_a_sender_times_out(tmp_path):
    teleop = PoseStreamTeleop(
        PoseStreamTeleopConfig(port=0, calibration_dir=tmp_path, first_pose_timeout_s=0.05)
    )
    teleop.connect()
    with pytest.raises(TimeoutError, match="udp source"):
        teleop.get_action()
    teleop.disconnect()


def test_a_malformed_message_does_not_move_the_robot(tmp_path):
    def final_state(lines):
        teleop = _file_teleop(tmp_path, lines)
        config = ChopsticksRobotConfig(calibration_dir=tmp_path, seed=2, model_error=0, actuation_noise=0)
        with ChopsticksRobot(config) as robot:
            teleop.connect()
            for _ in lines:
                robot.send_action(teleop.get_action())
            teleop.disconnect()
            return robot.get_observation()

    good = encode_message(POSE)
    bad = [b'{"pose": [0.4, 0, 0.1, 1, 0, 0, 0, -Infinity]}', b'{"pose": [9, 9, 9]}']
    assert final_state([good, *bad]) == final_state([good, good, good])
    assert final_state([good, *bad]) != final_state([good, encode_message(OTHER), encode_message(OTHER)])


def test_messages_that_used_to_crash_are_rejected_and_the_next_pose_followed(tmp_path):
    assert len(HUGE_INT) < MAX_MESSAGE_BYTES and len(DEEP) < MAX_MESSAGE_BYTES
    teleop = _file_teleop(tmp_path, [encode_message(POSE), HUGE_INT, DEEP, encode_message(OTHER)])
    teleop.connect()
    actions = [_pose(teleop.get_action()) for _ in range(4)]
    np.testing.assert_array_equal(actions[1], POSE)
    np.testing.assert_array_equal(actions[2], POSE)
    np.testing.assert_array_equal(actions[3], OTHER)
    assert teleop.rejected == 2 and "line 3" in teleop.last_error
    teleop.disconnect()


def test_seq_out_of_range_is_rejected_and_a_restarted_sender_is_followed(tmp_path):
    last = SEQ_RESTART_GAP + 6
    teleop = _file_teleop(
        tmp_path,
        [
            encode_message(POSE, seq=last - 1),
            b'{"seq": 1' + b"0" * 400 + b', "pose": [0.46, -0.01, 0.11, 0, 0, 1, 0, 0.2]}',
            encode_message(OTHER, seq=last),
            encode_message(POSE, seq=last - SEQ_RESTART_GAP),  # not far enough below: stale
            encode_message(POSE, seq=0),  # far below: the sender restarted
            encode_message(OTHER, seq=1),
            encode_message(POSE, seq=MAX_SEQ),
            encode_message(OTHER, seq=3),  # far below a bogus maximal seq: a new stream
        ],
    )
    teleop.connect()
    actions = [_pose(teleop.get_action()) for _ in range(8)]
    for action, expected in zip(actions, [POSE, POSE, OTHER, OTHER, POSE, OTHER, POSE, OTHER], strict=True):
        np.testing.assert_array_equal(action, expected)
    assert teleop.rejected == 2
    teleop.disconnect()


def test_a_udp_flood_is_bounded_and_the_next_valid_pose_followed_at_once(tmp_path, caplog):
    teleop = PoseStreamTeleop(
        PoseStreamTeleopConfig(port=0, calibration_dir=tmp_path, first_pose_timeout_s=2)
    )
    teleop.connect()
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    flood = [b"{not json"] * 150 + [HUGE_INT, DEEP]  # a default receive buffer holds ~250 small datagrams
    try:
        sender.sendto(encode_message(POSE, seq=1), teleop.source.address)
        time.sleep(0.05)
        np.testing.assert_array_equal(_pose(teleop.get_action()), POSE)
        for raw in flood:
            sender.sendto(raw, teleop.source.address)
        sender.sendto(encode_message(OTHER, seq=2), teleop.source.address)
        time.sleep(0.2)  # loopback delivery
        with caplog.at_level(logging.ERROR):
            np.testing.assert_array_equal(_pose(teleop.get_action()), OTHER)
        assert teleop.rejected == MAX_MESSAGES - 1 and teleop.dropped == len(flood) + 1 - MAX_MESSAGES
        assert len(caplog.records) == LOGGED_REJECTIONS + 1  # then one summary
        assert (
            f"{MAX_MESSAGES - 1 - LOGGED_REJECTIONS} more message(s) rejected" in caplog.records[-1].message
        )
    finally:
        sender.close()
        teleop.disconnect()
