"""The Dynamixel twin (tests/twin/dynamixel.py) against LeRobot's real DynamixelMotorsBus and
dynamixel_sdk: bytes on a pty, the joints moved by MuJoCo. Each test starts and stops its own twin.

The errors LeRobot 0.6 gives for each fault are recorded here, as the hardware backend sees them.
"""

import math
import os
import termios
import time

import dynamixel_sdk as dxl
import pytest
import serial
from lerobot.motors import Motor, MotorNormMode
from lerobot.motors.dynamixel import DynamixelMotorsBus
from twin.dynamixel import (
    DEFAULT_CHAIN,
    HEADER,
    HW_OVERHEATING,
    RESOLUTION,
    DynamixelTwin,
    WireStats,
    build_packet,
    bus_motors,
    crc16,
)

# A real assembly's shaft ticks at each joint's zero: not the uncalibrated 2048.
OFFSETS = {
    "base_yaw": 1500,
    "shoulder_pitch": 3000,
    "elbow_pitch": 1500,
    "wrist_pitch": 2500,
    "wrist_yaw": 1800,
    "wrist_roll": 2200,
    "opening": 900,
}
NAMES = [s.name for s in DEFAULT_CHAIN]
TICKS_PER_RAD = RESOLUTION / (2 * math.pi)


@pytest.fixture
def twin(tmp_path):
    with DynamixelTwin(mounting_offsets=OFFSETS, link=tmp_path / "ttyCHOP") as twin:
        yield twin
        assert not twin.errors, twin.errors[0]


@pytest.fixture
def bus(twin):
    bus = DynamixelMotorsBus(twin.port, bus_motors())
    bus.connect()
    yield bus
    if bus.is_connected:
        bus.port_handler.closePort()


def expected_present(twin, name, homing=0, reverse=False):
    shaft = OFFSETS[name] + twin.joint_angles()[name] * TICKS_PER_RAD
    return round(RESOLUTION - shaft if reverse else shaft) + homing


def _sdk_frame(sdk, dxl_id, body):
    """The bytes dynamixel_sdk's txPacket writes for ``body`` (instruction + parameters)."""
    packet = [0xFF, 0xFF, 0xFD, 0, dxl_id, (len(body) + 2) & 0xFF, (len(body) + 2) >> 8, *body, 0, 0]
    written = []
    port = type("Port", (), {"is_using": False, "clearPort": lambda self: None})()
    port.writePort = lambda data: written.append(bytes(data)) or len(data)
    assert sdk.txPacket(port, packet) == dxl.COMM_SUCCESS
    return written[0]


def test_crc16_and_framing_are_the_sdks():
    sdk = dxl.PacketHandler(2.0)
    data = bytes(range(256)) * 3
    assert crc16(data) == sdk.updateCRC(0, list(data), len(data))
    body = bytes([0x03, 116, 0, 0x10, 0x08, 0, 0])  # Write Goal_Position 2064
    assert _sdk_frame(sdk, 3, body) == build_packet(3, body)
    # dynamixel_sdk 3.8 does not stuff what it sends (txPacket drops addStuffing's new list): FF FF FD
    # in the data goes out as is, with the unstuffed length and CRC; the twin stuffs what it sends.
    body = bytes([0x03, 20, 0, 0xFF, 0xFF, 0xFF, 0xFF, 0xFD, 0, 0, 0])
    unstuffed = HEADER + bytes([1, len(body) + 2, 0]) + body
    assert _sdk_frame(sdk, 1, body) == unstuffed + crc16(unstuffed).to_bytes(2, "little")
    assert build_packet(1, body)[7:-2] == bytes([0x03, 20, 0, 0xFF, 0xFF, 0xFF, 0xFF, 0xFD, 0xFD, 0, 0, 0])


def test_sdk_broadcast_ping_and_byte_stuffing(twin):
    port = dxl.PortHandler(twin.link)
    sdk = dxl.PacketHandler(2.0)
    assert port.openPort()
    try:
        found, comm = sdk.broadcastPing(port)
        assert comm == dxl.COMM_SUCCESS, sdk.getTxRxResult(comm)
        assert list(found) == [s.id for s in DEFAULT_CHAIN]  # every servo, in ID order
        assert {i: v[0] for i, v in found.items()} == {
            s.id: DynamixelMotorsBus.model_number_table[s.model] for s in DEFAULT_CHAIN
        }
        # Homing_Offset = -1 and Moving_Threshold = 253 in one write: FF FF FF FF FD on the wire.
        data = [0xFF, 0xFF, 0xFF, 0xFF, 0xFD, 0, 0, 0]
        comm, err = sdk.writeTxRx(port, 1, 20, 8, data)
        assert (comm, err) == (dxl.COMM_SUCCESS, 0)
        read, comm, err = sdk.readTxRx(port, 1, 20, 8)
        assert (read, comm, err) == (data, dxl.COMM_SUCCESS, 0)
        assert twin.servo("base_yaw").get("Homing_Offset") == -1
        frames = list(twin.wire_log)[-4:]  # the write, its status, the read, its status
        assert [d for d, _ in frames] == ["host", "servo", "host", "servo"]
        assert frames[3][1][7:-2] == bytes([0x55, 0, 0xFF, 0xFF, 0xFF, 0xFF, 0xFD, 0xFD, 0, 0, 0])  # stuffed
    finally:
        port.closePort()


def test_connect_passes_the_handshake_and_the_model_check(twin):
    bus = DynamixelMotorsBus(twin.port, bus_motors())
    bus.connect()
    assert bus.is_connected
    assert bus.ping("opening") == 1200 and bus.read("Firmware_Version", "base_yaw") > 0
    bus.disconnect()
    wrong = bus_motors() | {"elbow_pitch": Motor(3, "xl430-w250", MotorNormMode.DEGREES)}
    with pytest.raises(RuntimeError) as e:
        DynamixelMotorsBus(twin.port, wrong).connect()
    assert "Motors with incorrect model numbers:\n  - 3 (elbow_pitch): expected 1060, found 1020" in str(
        e.value
    )


def test_sync_read_and_sync_write_round_trip(twin, bus):
    present = bus.sync_read("Present_Position", normalize=False)
    assert present == {n: expected_present(twin, n) for n in NAMES}
    goal = {n: 100 + 37 * i for i, n in enumerate(NAMES)}  # torque off: stored, no motion
    bus.sync_write("Goal_Position", goal, normalize=False)
    assert bus.sync_read("Goal_Position", normalize=False) == goal
    bus.configure_motors()  # Return_Delay_Time 0 on every servo
    assert set(bus.sync_read("Return_Delay_Time").values()) == {0}


def test_goal_position_moves_the_joint_with_torque_on(twin, bus):
    bus.enable_torque()
    start = bus.sync_read("Present_Position", normalize=False)
    goal = dict(start)
    goal["base_yaw"] += 300
    goal["shoulder_pitch"] -= 200  # up, away from the plate
    goal["wrist_roll"] -= 250
    goal["opening"] += 60
    bus.sync_write("Goal_Position", goal, normalize=False)
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        present = bus.sync_read("Present_Position", normalize=False)
        if all(abs(present[n] - goal[n]) <= 5 for n in NAMES):
            break
        time.sleep(0.02)
    assert all(abs(present[n] - goal[n]) <= 5 for n in NAMES), (present, goal)
    angles = twin.joint_angles()
    assert angles["base_yaw"] == pytest.approx(
        (goal["base_yaw"] - OFFSETS["base_yaw"]) / TICKS_PER_RAD, abs=0.01
    )
    with pytest.raises(RuntimeError, match="torque is on"):
        twin.move_by_hand({"base_yaw": 0.0})


def test_by_hand_with_torque_off_homing_offset_and_drive_mode(twin, bus):
    twin.move_by_hand({"base_yaw": 0.3, "wrist_yaw": -0.4})
    present = bus.sync_read("Present_Position", ["base_yaw", "wrist_yaw"], normalize=False)
    assert present["base_yaw"] == round(OFFSETS["base_yaw"] + 0.3 * TICKS_PER_RAD)
    assert present["wrist_yaw"] == round(OFFSETS["wrist_yaw"] - 0.4 * TICKS_PER_RAD)
    time.sleep(0.2)  # limp, gravity-compensated and damped: it stays where the hand left it
    assert bus.read("Present_Position", "base_yaw", normalize=False) == present["base_yaw"]
    # Present_Position = actual + Homing_Offset (signed), as LeRobot's half-turn homing assumes.
    bus.write("Homing_Offset", "base_yaw", -700, normalize=False)
    assert bus.read("Present_Position", "base_yaw", normalize=False) == present["base_yaw"] - 700
    homings = bus.set_half_turn_homings(["wrist_yaw"])
    assert bus.read("Present_Position", "wrist_yaw", normalize=False) == 2047
    assert abs(homings["wrist_yaw"] - (2047 - present["wrist_yaw"])) <= 2
    # Drive_Mode bit 0: reverse, the count mirrored about the half turn and running the other way.
    bus.write("Drive_Mode", "base_yaw", 1)
    assert bus.read("Present_Position", "base_yaw", normalize=False) == expected_present(
        twin, "base_yaw", homing=-700, reverse=True
    )
    before = bus.read("Present_Position", "base_yaw", normalize=False)
    twin.move_by_hand({"base_yaw": 0.4})
    after = bus.read("Present_Position", "base_yaw", normalize=False)
    assert after - before == -round(0.1 * TICKS_PER_RAD) or after - before == -round(0.1 * TICKS_PER_RAD) - 1
    # And a goal is read in the same frame: torque on holds, a goal moves it back to 0.3 rad.
    bus.enable_torque("base_yaw")
    bus.write("Goal_Position", "base_yaw", before, normalize=False)
    time.sleep(0.5)
    assert twin.joint_angles()["base_yaw"] == pytest.approx(0.3, abs=0.005)


def test_eeprom_with_torque_on_and_goal_out_of_limits(twin, bus):
    bus.enable_torque()
    # LeRobot raises RuntimeError for a status packet's error byte (Access Error 0x07 here).
    with pytest.raises(RuntimeError) as e:
        bus.write("Homing_Offset", "elbow_pitch", 10, normalize=False)
    assert str(e.value) == (
        "Failed to write 'Homing_Offset' on id_=3 with '10' after 1 tries. "
        "[RxPacketError] Writing or Reading is not available to target address!"
    )
    assert twin.servo("elbow_pitch").get("Homing_Offset") == 0
    with bus.torque_disabled("elbow_pitch"):
        bus.write("Min_Position_Limit", "elbow_pitch", 1000, normalize=False)
        bus.write("Max_Position_Limit", "elbow_pitch", 3500, normalize=False)
    held = bus.read("Goal_Position", "elbow_pitch", normalize=False)
    with pytest.raises(RuntimeError) as e:
        bus.write("Goal_Position", "elbow_pitch", 3600, normalize=False)
    assert str(e.value) == (
        "Failed to write 'Goal_Position' on id_=3 with '3600' after 1 tries. "
        "[RxPacketError] The data value exceeds the limit value!"
    )
    bus.sync_write("Goal_Position", {"elbow_pitch": 900}, normalize=False)  # no status: ignored silently
    assert bus.read("Goal_Position", "elbow_pitch", normalize=False) == held


def test_a_silent_servo(twin, bus):
    twin.silence("elbow_pitch")
    with pytest.raises(ConnectionError) as e:
        bus.sync_read("Present_Position", normalize=False)
    # LeRobot names the ids of the whole sync read, not the servo that did not answer.
    assert str(e.value) == (
        "Failed to sync read 'Present_Position' on ids=[1, 2, 3, 4, 5, 6, 7] after 1 tries. "
        "[TxRxResult] There is no status packet!"
    )
    with pytest.raises(
        ConnectionError, match=r"^Failed to read 'Present_Position' on id_=3 after 1 tries\. "
    ):
        bus.read("Present_Position", "elbow_pitch", normalize=False)
    assert bus.ping("elbow_pitch") is None and bus.ping("wrist_pitch") == 1020
    with pytest.raises(RuntimeError) as e:
        DynamixelMotorsBus(twin.port, bus_motors()).connect()
    assert "motor check failed" in str(e.value) and "Missing motor IDs:\n  - 3 (expected model: 1020)" in str(
        e.value
    )
    twin.silence("elbow_pitch", False)
    assert len(bus.sync_read("Present_Position", normalize=False)) == 7


def test_a_bad_crc(twin, bus):
    twin.corrupt_next_status("wrist_yaw")
    with pytest.raises(ConnectionError) as e:
        bus.sync_read("Present_Position", normalize=False)
    assert str(e.value) == (
        "Failed to sync read 'Present_Position' on ids=[1, 2, 3, 4, 5, 6, 7] after 1 tries. "
        "[TxRxResult] Incorrect status packet!"
    )
    time.sleep(0.05)  # the late answers of ids 6 and 7 are still in the host's buffer: the SDK skips them
    assert len(bus.sync_read("Present_Position", normalize=False)) == 7
    twin.corrupt_next_status("wrist_yaw")
    with pytest.raises(
        ConnectionError, match=r"on id_=5 after 1 tries\. \[TxRxResult\] Incorrect status packet!$"
    ):
        bus.read("Present_Position", "wrist_yaw", normalize=False)
    twin.corrupt_next_status("wrist_yaw")
    assert bus.read("Present_Position", "wrist_yaw", normalize=False, num_retry=1) > 0  # a retry recovers


def test_a_hardware_error_bit(twin, bus):
    bus.enable_torque()
    twin.set_hardware_error("wrist_roll", HW_OVERHEATING)
    # Sync Read ignores status error bytes: the bits are readable that way...
    assert bus.sync_read("Hardware_Error_Status", normalize=False) == {
        n: 4 * (n == "wrist_roll") for n in NAMES
    }
    assert bus.sync_read("Torque_Enable", ["wrist_roll", "wrist_yaw"]) == {"wrist_roll": 0, "wrist_yaw": 1}
    assert bus.sync_read("Present_Temperature", ["wrist_roll"])["wrist_roll"] > 72  # its Temperature_Limit
    # ...while every Read/Write of the servo raises on its Alert bit, disable_torque in disconnect too.
    alert = (
        "[RxPacketError] Hardware error occurred. Check the error at Control Table (Hardware Error Status)!"
    )
    with pytest.raises(RuntimeError) as e:
        bus.read("Hardware_Error_Status", "wrist_roll", normalize=False)
    assert str(e.value) == f"Failed to read 'Hardware_Error_Status' on id_=6 after 1 tries. {alert}"
    with pytest.raises(RuntimeError) as e:
        bus.disconnect()
    assert str(e.value) == f"Failed to write 'Torque_Enable' on id_=6 with '0' after 6 tries. {alert}"
    assert bus.is_connected  # the port stays open: torque off of 1..5 was written, 7's was not
    assert bus.sync_read("Torque_Enable", normalize=False)["opening"] == 1
    # Reboot (dynamixel_sdk) clears it, as on the servo.
    assert bus.packet_handler.reboot(bus.port_handler, 6) == (dxl.COMM_SUCCESS, 0x80)
    assert bus.read("Hardware_Error_Status", "wrist_roll") == 0


def test_the_port_vanishes(twin, bus):
    twin.vanish_port()
    # pyserial raises from inside the sync read (LeRobot does not wrap it): from the read of the
    # reply, or, where the pty still held output when it closed (a loaded machine), from the
    # SDK's flush before the instruction (termios.error, not an OSError)...
    with pytest.raises((serial.SerialException, termios.error)) as e:
        bus.sync_read("Present_Position", normalize=False)
    assert str(e.value) in (
        "device reports readiness to read but returned no data (device disconnected or multiple access on port?)",
        "(5, 'Input/output error')",
    )
    # ...which leaves the SDK's port "in use": every later call is a ConnectionError...
    with pytest.raises(ConnectionError, match=r"\[TxRxResult\] Port is in use!$"):
        bus.sync_read("Present_Position", normalize=False)
    # ...and disconnect's torque off fails in the SDK's flush (termios.error, not an OSError).
    with pytest.raises(Exception, match="Input/output error") as e:
        bus.disconnect()
    assert not isinstance(e.value, OSError)
    assert not os.path.lexists(twin.link)
    with pytest.raises(ConnectionError, match="Could not connect on port") as e:
        DynamixelMotorsBus(twin.link, bus_motors()).connect()
    assert isinstance(e.value.__cause__, serial.SerialException)


def test_wire_traffic_per_tick_and_real_time(twin, bus):
    bus.enable_torque()
    start = twin.traffic()
    ticks = 20
    for _ in range(ticks):  # one control tick: read the joints, write the goals
        present = bus.sync_read("Present_Position", normalize=False)
        bus.sync_write("Goal_Position", present, normalize=False)
    time.sleep(0.05)  # the last Sync Write has no answer: let the twin read it
    per_tick = twin.traffic() - start
    # Sync Read of 4 bytes from 7 ids: 14 + 7 = 21 bytes out, 7 status packets of 15 bytes back;
    # Sync Write of 4 bytes to 7 ids: 14 + 7 * 5 = 49 bytes out, no status packet.
    assert per_tick == WireStats(
        host_bytes=ticks * 70, host_packets=ticks * 2, servo_bytes=ticks * 105, servo_packets=ticks * 7
    )
    wall, sim = time.perf_counter(), twin.sim_time
    time.sleep(0.5)
    assert twin.sim_time - sim == pytest.approx(time.perf_counter() - wall, abs=0.05)
    assert 0 <= twin.lag < 0.05 and twin.max_lag < 0.5
    assert not twin.is_success and twin.object_pos[2] < 0.05  # the cube lies on the plate


def test_setup_motor_on_a_factory_fresh_servo():
    # A new XM430 (ID 1 at 57600 bps) alone on the bus; LeRobot's setup_motor gives it ID 3 at 1 Mbps.
    others = [n for n in NAMES if n != "elbow_pitch"]
    with DynamixelTwin(registers={"elbow_pitch": {"ID": 1, "Baud_Rate": 1}}) as twin:
        for name in others:
            twin.silence(name)
        bus = DynamixelMotorsBus(twin.port, bus_motors())
        try:
            bus.setup_motor("elbow_pitch", initial_baudrate=57_600)
            assert twin.servo("elbow_pitch").id == 3 and twin.servo("elbow_pitch").baudrate == 1_000_000
            assert bus.ping("elbow_pitch") == 1020
        finally:
            bus.port_handler.closePort()
