"""NatNet tracking: the rigid-body source and the chopsticks_natnet teleoperator against the NatNet
server stand-in (tests/twin/natnet_server.py) on loopback, through the real ``natnet`` client."""

import logging
import math
import socket
import struct
import sys
import threading
import time

import mujoco
import numpy as np
import pytest

pytest.importorskip("natnet")

from lerobot.scripts import lerobot_teleoperate
from lerobot.teleoperators import make_teleoperator_from_config
from twin.natnet_server import NatNetServer, _free_udp_port

from lerobot_chopsticks.layout import ACTION_NAMES, OPENING_RANGE
from lerobot_chopsticks.robots.chopsticks.chopsticks import ChopsticksRobot
from lerobot_chopsticks.teleoperators.natnet.config_natnet import NatNetTeleopConfig
from lerobot_chopsticks.teleoperators.natnet.natnet import NatNetTeleop
from lerobot_chopsticks.tracking.config_natnet import NatNetConfig
from lerobot_chopsticks.tracking.natnet_source import (
    NatNetRigidBodySource,
    StalePoseError,
    UnknownRigidBodyError,
)
from lerobot_chopsticks.tracking.transforms import fit_base_transform, frame_quaternion, pivot_calibration

BODIES = ["cube", "chopstick_bottom", "chopstick_top"]
# Motive's default frame is Y up; this base transform turns it into the robot's Z up (+90 deg about
# x) and puts the tracker's origin at (0.5, -0.1, 0.02) in the robot base frame.
BASE_T = (0.5, -0.1, 0.02)
BASE_Q = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)


def axis_angle(axis, angle) -> np.ndarray:
    q, axis = np.empty(4), np.asarray(axis, dtype=np.float64)
    mujoco.mju_axisAngle2Quat(q, axis / np.linalg.norm(axis), angle)
    return q


def mat(q) -> np.ndarray:
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=np.float64))
    return m.reshape(3, 3)


def mul(a, b) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mulQuat(q, np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    return q


def same_rotation(q1, q2, atol=1e-6) -> None:
    np.testing.assert_allclose(mat(q1), mat(q2), atol=atol)


# Generous timeouts and stale_after_s: the tests share two CPU cores with whatever else runs.
def wait_for(predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not (result := predicate()):
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout} s")
        time.sleep(0.005)
    return result


def sample(source, name, stale=False):
    """The first sample of ``name`` that is fresh (or, with ``stale=True``, stale)."""

    def poll():
        pose = source.latest(name)
        return pose if pose.stale == stale else None

    return wait_for(poll)


def fresh(source, name):
    return sample(source, name)


def multicast_works() -> bool:
    group, port = "239.255.42.99", _free_udp_port()
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx,
    ):
        try:
            rx.bind((group, port))
            rx.setsockopt(
                socket.IPPROTO_IP,
                socket.IP_ADD_MEMBERSHIP,
                socket.inet_aton(group) + socket.inet_aton("127.0.0.1"),
            )
            rx.settimeout(0.5)
            tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
            tx.sendto(b"probe", (group, port))
            return rx.recv(16) == b"probe"
        except OSError:
            return False


@pytest.fixture
def server():
    with NatNetServer(BODIES, version=(4, 1), rate_hz=200) as s:
        yield s


def source_config(server, **overrides) -> NatNetConfig:
    fields = dict(
        transmission=server.transmission,
        command_port=server.command_port,
        data_port=server.data_port,
        base_translation=BASE_T,
        base_quaternion=BASE_Q,
        stale_after_s=0.5,
        connect_timeout_s=5.0,
    )
    return NatNetConfig(**{**fields, **overrides})


def expected_in_base(position, quat):
    return mat(BASE_Q) @ np.asarray(position) + np.asarray(BASE_T), mul(BASE_Q, quat)


@pytest.mark.parametrize("transmission", ["unicast", "multicast"])
@pytest.mark.parametrize("version", [(3, 1), (4, 0), (4, 1)])
def test_the_source_reads_a_sent_pose_in_the_robot_base_frame(version, transmission):
    if transmission == "multicast" and not multicast_works():
        pytest.skip("no multicast on this machine's loopback")
    data_port = _free_udp_port()
    with NatNetServer(
        BODIES, version=version, rate_hz=200, transmission=transmission, data_port=data_port
    ) as s:
        position, quat = (0.1, 0.25, -0.3), axis_angle([0.3, -1.0, 0.5], 0.8)
        s.set_pose("cube", position, quat)
        with NatNetRigidBodySource(source_config(s)) as source:
            assert source.protocol_version[:2] == version
            assert source.names() == sorted(BODIES)
            cube = fresh(source, "cube")
            want_position, want_quat = expected_in_base(position, quat)
            np.testing.assert_allclose(cube.position, want_position, atol=1e-6)  # float32 on the wire
            same_rotation(cube.quaternion, want_quat)
            assert cube.quaternion[0] >= 0 and cube.quaternion.shape == (4,)
            assert 0 <= cube.age_s <= 0.5 and cube.reason == "" and cube.frame_number > 0
            # A body Motive describes but has not tracked yet: stale, no pose, never a zero pose.
            never = source.latest("chopstick_top")
            assert never.stale and never.age_s == math.inf and "tracking_valid false" in never.reason
            with pytest.raises(StalePoseError, match="chopstick_top"):
                never.position  # noqa: B018


def test_a_body_goes_stale_when_the_stream_stops_and_recovers(server):
    server.set_pose("cube", (0.0, 0.1, 0.0))
    with NatNetRigidBodySource(source_config(server, stale_after_s=0.1)) as source:
        fresh(source, "cube")
        server.stop_sending()
        stopped = time.monotonic()
        cube = sample(source, "cube", stale=True)
        assert time.monotonic() - stopped >= 0.1 - 0.01  # not before stale_after_s
        assert cube.age_s > 0.1 and "no frame of data" in cube.reason
        with pytest.raises(StalePoseError, match="stale"):
            cube.quaternion  # noqa: B018
        server.set_pose("cube", (0.0, 0.2, 0.0))
        server.resume_sending()
        np.testing.assert_allclose(
            fresh(source, "cube").position, expected_in_base((0, 0.2, 0), [1, 0, 0, 0])[0], atol=1e-6
        )


def test_tracking_valid_false_is_stale_at_once_and_recovers(server):
    server.set_pose("cube", (0.0, 0.1, 0.0))
    # stale_after_s long: what makes it stale here is the flag, not the age.
    with NatNetRigidBodySource(source_config(server, stale_after_s=5.0)) as source:
        fresh(source, "cube")
        server.set_tracked("cube", False)  # the server now sends a zero pose with tracking_valid 0
        cube = sample(source, "cube", stale=True)
        assert "tracking lost" in cube.reason and "tracking_valid false" in cube.reason
        assert cube.age_s < 5.0
        with pytest.raises(StalePoseError):
            cube.position  # noqa: B018
        server.set_pose("cube", (0.3, 0.1, 0.0))
        np.testing.assert_allclose(
            fresh(source, "cube").position, expected_in_base((0.3, 0.1, 0), [1, 0, 0, 0])[0], atol=1e-6
        )


def test_a_body_missing_from_the_frames_goes_stale():
    with NatNetServer(["cube"], rate_hz=200) as s:
        s.set_pose("cube", (0.0, 0.0, 0.0))
        with NatNetRigidBodySource(source_config(s, stale_after_s=0.3)) as source:
            fresh(source, "cube")
            with s._lock:
                s._bodies["cube"].id = 99  # the frames carry another body now; cube is described, unseen
            cube = sample(source, "cube", stale=True)
            assert "not in the server's frames" in cube.reason


def test_an_unknown_name_lists_the_names_the_server_describes(server):
    with NatNetRigidBodySource(source_config(server)) as source:
        with pytest.raises(UnknownRigidBodyError) as error:
            source.latest("ball")
        message = str(error.value)
        assert "'ball'" in message and str(sorted(BODIES)) in message
        assert isinstance(error.value, KeyError)


def test_no_server_is_a_clear_connection_error():
    config = NatNetConfig(transmission="unicast", command_port=_free_udp_port(), connect_timeout_s=0.3)
    with pytest.raises(ConnectionError, match=rf"127\.0\.0\.1:{config.command_port} \(unicast.*Motive"):
        NatNetRigidBodySource(config).connect()


def test_latest_is_cheap_and_safe_from_many_threads(server):
    server.set_pose("cube", (0.0, 0.1, 0.0))
    with NatNetRigidBodySource(source_config(server, stale_after_s=5.0)) as source:
        fresh(source, "cube")
        errors, calls = [], 2000

        def read():
            try:
                for _ in range(calls):
                    pose = source.latest("cube")
                    assert not pose.stale and pose.position.shape == (3,)
            except Exception as e:
                errors.append(e)

        start = time.perf_counter()
        threads = [threading.Thread(target=read) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        per_call = (time.perf_counter() - start) / (4 * calls)
        assert not errors and source.callback_errors == 0
        assert per_call < 1e-3  # about 25 us here; the robot calls it once per 10 ms tick


def test_config_validation():
    with pytest.raises(ValueError, match="transmission"):
        NatNetConfig(transmission="broadcast")
    with pytest.raises(ValueError, match="base_quaternion"):
        NatNetConfig(base_quaternion=(1.0, 0.0, 0.1, 0.0))
    with pytest.raises(ValueError, match="stale_after_s"):
        NatNetConfig(stale_after_s=0)
    with pytest.raises(ValueError, match="two rigid bodies"):
        NatNetTeleopConfig(body="a", top_body="a")
    with pytest.raises(ValueError, match="tip_quaternion"):
        NatNetTeleopConfig(tip_quaternion=(0.0, 0.0, 0.0, 0.0))


def test_calibration_helpers_recover_known_transforms():
    rng = np.random.default_rng(0)
    q_true, t_true = axis_angle([0.2, 0.9, -0.4], 1.3), np.array([0.4, -0.2, 0.1])
    tracker = rng.uniform(-0.5, 0.5, size=(6, 3))
    base = tracker @ mat(q_true).T + t_true
    t, q = fit_base_transform(tracker, base)
    np.testing.assert_allclose(t, t_true, atol=1e-9)
    same_rotation(q, q_true, atol=1e-9)

    tip, pivot = np.array([0.21, 0.004, -0.01]), np.array([0.3, 0.0, 0.05])
    quats = [axis_angle(rng.normal(size=3), rng.uniform(0.2, 0.8)) for _ in range(8)]
    positions = [pivot - mat(q) @ tip for q in quats]
    found, residual = pivot_calibration(positions, quats)
    np.testing.assert_allclose(found, tip, atol=1e-9)
    assert residual < 1e-9

    q = frame_quaternion([0.0, 1.0, 0.0], [0.0, 0.1, 1.0])  # x -> y, z -> z
    np.testing.assert_allclose(mat(q), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)


# --- the teleoperator ------------------------------------------------------------------------------
TIP_T = (0.18, 0.005, -0.01)
TIP_Q = tuple(axis_angle([0.0, 0.0, 1.0], 0.3))
CLOSED = 0.05


def teleop_config(server, tmp_path, **overrides) -> NatNetTeleopConfig:
    fields = dict(
        tracking=source_config(server),
        tip_translation=TIP_T,
        tip_quaternion=TIP_Q,
        top_axis=(1.0, 0.0, 0.0),
        closed_angle_rad=CLOSED,
        first_pose_timeout_s=2.0,
        calibration_dir=tmp_path,
    )
    return NatNetTeleopConfig(**{**fields, **overrides})


def send_sticks(server, position, quat, angle):
    """The bottom stick's body at (position, quat); the top one's frame is the tip frame turned by
    ``angle`` about its z, so that its x axis (``top_axis``) makes ``angle`` with the bottom stick."""
    tip_q = mul(quat, TIP_Q)
    server.set_pose("chopstick_bottom", position, quat)
    server.set_pose(
        "chopstick_top", np.add(position, [0.0, 0.02, 0.0]), mul(tip_q, axis_angle([0, 0, 1], angle))
    )


def expected_action(position, quat, angle) -> np.ndarray:
    p_body, q_body = expected_in_base(position, quat)
    p_tip = p_body + mat(q_body) @ np.asarray(TIP_T)
    q_tip = mul(q_body, TIP_Q)
    q_tip = -q_tip if q_tip[0] < 0 else q_tip
    return np.array([*p_tip, *q_tip, np.clip(angle - CLOSED, *OPENING_RANGE)])


def action_array(action) -> np.ndarray:
    assert list(action) == list(ACTION_NAMES)
    return np.array([action[name] for name in ACTION_NAMES])


def test_the_action_is_the_calibrated_tip_pose_and_the_opening(server, tmp_path):
    teleop = make_teleoperator_from_config(teleop_config(server, tmp_path))
    assert isinstance(teleop, NatNetTeleop)
    position, quat, angle = (0.05, 0.3, -0.2), axis_angle([0.4, 1.0, -0.2], 0.9), 0.25
    send_sticks(server, position, quat, angle)
    teleop.connect()
    try:
        got = action_array(teleop.get_action())
        want = expected_action(position, quat, angle)
        np.testing.assert_allclose(got[:3], want[:3], atol=1e-6)
        same_rotation(got[3:7], want[3:7])
        assert got[3] >= 0
        assert got[7] == pytest.approx(angle - CLOSED, abs=1e-5)
        assert teleop.stick_angle_rad == pytest.approx(angle, abs=1e-5)
        # Sticks crossed beyond "closed": the opening stops at 0.
        send_sticks(server, position, quat, 0.01)
        wait_for(lambda: action_array(teleop.get_action())[7] == 0.0)
    finally:
        teleop.disconnect()
    assert not teleop.is_connected


def test_lost_tracking_holds_the_last_pose_and_warns_once_per_loss(server, tmp_path, caplog):
    position, quat = (0.05, 0.3, -0.2), axis_angle([0.0, 1.0, 0.0], 0.5)
    send_sticks(server, position, quat, 0.2)
    teleop = make_teleoperator_from_config(teleop_config(server, tmp_path))
    teleop.connect()
    try:
        held = action_array(teleop.get_action())
        caplog.set_level(logging.INFO, logger="lerobot_chopsticks.teleoperators.natnet.natnet")
        server.set_tracked("chopstick_top", False)
        wait_for(lambda: teleop.get_action() is not None and teleop.lost_since is not None)
        for _ in range(20):
            np.testing.assert_array_equal(action_array(teleop.get_action()), held)
            time.sleep(0.005)
        lost = [r for r in caplog.records if "tracking lost" in r.getMessage()]
        assert len(lost) == 1 and lost[0].levelno == logging.WARNING
        assert "'chopstick_top'" in lost[0].getMessage() and "tracking_valid false" in lost[0].getMessage()
        # Back: the new pose is followed, said once.
        moved = (0.1, 0.3, -0.2)
        send_sticks(server, moved, quat, 0.2)
        wait_for(lambda: not np.array_equal(action_array(teleop.get_action()), held))
        np.testing.assert_allclose(
            action_array(teleop.get_action())[:3], expected_action(moved, quat, 0.2)[:3], atol=1e-6
        )
        assert sum("tracking back" in r.getMessage() for r in caplog.records) == 1
        # A second loss (the stream stops) warns again.
        server.stop_sending()
        wait_for(
            lambda: teleop.get_action() is not None and teleop.lost_since is not None,
        )
        teleop.get_action()
        assert sum("tracking lost" in r.getMessage() for r in caplog.records) == 2 and teleop.losses == 2
    finally:
        teleop.disconnect()


def test_no_first_pose_times_out_naming_the_bodies(server, tmp_path):
    server.set_pose("chopstick_bottom", (0.0, 0.0, 0.0))  # the top stick is never tracked
    teleop = make_teleoperator_from_config(teleop_config(server, tmp_path, first_pose_timeout_s=0.3))
    teleop.connect()
    try:
        start = time.monotonic()
        with pytest.raises(TimeoutError, match=r"within 0\.3 s \('chopstick_top': not tracked since connect"):
            teleop.get_action()
        assert 0.3 <= time.monotonic() - start < 5.0
    finally:
        teleop.disconnect()


def test_an_unknown_body_fails_connect(server, tmp_path):
    teleop = make_teleoperator_from_config(teleop_config(server, tmp_path, top_body="stick_2"))
    with pytest.raises(UnknownRigidBodyError, match=r"'stick_2'.*'chopstick_bottom'"):
        teleop.connect()
    assert not teleop.is_connected


def test_lerobot_teleoperate_parses_and_runs_chopsticks_natnet(server, tmp_path, monkeypatch):
    position, quat, angle = (-0.05, 0.1, -0.4), axis_angle([0.0, 0.0, 1.0], 0.2), 0.15
    send_sticks(server, position, quat, angle)
    sent = []
    send_action = ChopsticksRobot.send_action
    monkeypatch.setattr(
        ChopsticksRobot, "send_action", lambda self, a: sent.append(a) or send_action(self, a)
    )
    seen_configs = []
    make = lerobot_teleoperate.make_teleoperator_from_config
    monkeypatch.setattr(
        lerobot_teleoperate, "make_teleoperator_from_config", lambda c: seen_configs.append(c) or make(c)
    )
    args = [
        "--robot.type=chopsticks",
        f"--robot.calibration_dir={tmp_path}",
        "--teleop.type=chopsticks_natnet",
        f"--teleop.calibration_dir={tmp_path}",
        "--teleop.tracking.transmission=unicast",
        f"--teleop.tracking.command_port={server.command_port}",
        f"--teleop.tracking.base_translation=[{','.join(map(str, BASE_T))}]",
        f"--teleop.tracking.base_quaternion=[{','.join(map(str, BASE_Q))}]",
        f"--teleop.tip_translation=[{','.join(map(str, TIP_T))}]",
        f"--teleop.tip_quaternion=[{','.join(map(str, TIP_Q))}]",
        f"--teleop.closed_angle_rad={CLOSED}",
        "--fps=100",
        "--teleop_time_s=0.3",
    ]
    monkeypatch.setattr(sys, "argv", ["lerobot-teleoperate", *args])
    lerobot_teleoperate.main()
    (config,) = seen_configs
    assert isinstance(config, NatNetTeleopConfig) and config.tracking.transmission == "unicast"
    assert len(sent) >= 3
    want = expected_action(position, quat, angle)
    got = action_array(sent[-1])
    np.testing.assert_allclose(got[:3], want[:3], atol=1e-6)
    same_rotation(got[3:7], want[3:7])
    assert got[7] == pytest.approx(want[7], abs=1e-5)


def test_the_server_stand_in_answers_like_motive():
    """The stand-in's wire: server info, model definitions, an unrecognised request, keep-alives."""
    with NatNetServer(["cube"], version=(4, 1)) as s, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as c:
        c.settimeout(1.0)
        c.sendto(struct.pack("<HH", 0, 5) + b"Ping\0", ("127.0.0.1", s.command_port))
        info = c.recv(65536)
        message_id, size = struct.unpack_from("<HH", info)
        assert message_id == 1 and size == len(info) - 4
        assert info[4:260].rstrip(b"\0") == b"NatNetServer twin" and tuple(info[264:268]) == (4, 1, 0, 0)
        c.sendto(struct.pack("<HH", 4, 1) + b"\0", ("127.0.0.1", s.command_port))
        while (reply := c.recv(65536))[:2] != struct.pack("<H", 5):  # frames arrive too (unicast)
            pass
        assert struct.unpack_from("<IIII", reply, 4)[:2] == (1, 1) and b"cube\0" in reply
        c.sendto(struct.pack("<HH", 42, 0), ("127.0.0.1", s.command_port))
        while (reply := c.recv(65536))[:2] != struct.pack("<H", 100):
            pass
        assert s.clients and s.requests[:3] == [0, 4, 42]
