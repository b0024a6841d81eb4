"""A Dynamixel Protocol 2.0 servo chain behind a pseudo-terminal, its servos moved by MuJoCo.

What it is
    The digital twin of the arm's servo bus (issue 30 part 3). ``DynamixelTwin`` opens a pty
    (``os.openpty``); its slave's path (``twin.port``, e.g. ``/dev/pts/7``, or the optional symlink
    ``link``) is what ``--robot.port`` / ``DynamixelMotorsBus(port=...)`` gets. LeRobot's real
    ``lerobot.motors.dynamixel.DynamixelMotorsBus`` and ``dynamixel_sdk`` open it with pyserial and
    do their real serial I/O; the twin answers on the master side byte for byte as a chain of
    X-series servos would. Each servo drives one joint of the project's MJCF
    (``lerobot_chopsticks.sim.env.ChopsticksEnv``: its model, data, reset and success check), and
    the physics, stepped in a thread to follow wall-clock time, decides where the joints are.

What is emulated
    - Framing: header FF FF FD 00, ID, length, instruction, parameters, CRC-16 (polynomial 0x8005,
      dynamixel_sdk's ``updateCRC``), byte stuffing (FF FF FD -> FF FF FD FD) in both directions
      (instruction packets are framed by their length field, so an unstuffed one is read too:
      dynamixel_sdk 3.8's ``txPacket`` drops ``addStuffing``'s result when the length grows, and
      sends host data containing FF FF FD unstuffed, with the unstuffed length and CRC);
      status packets (instruction 0x55) with the error byte, the Alert bit 0x80 while the servo's
      Hardware_Error_Status is non-zero.
    - Instructions: Ping (also broadcast: every servo answers, in ID order), Read, Write,
      Sync Read, Sync Write (what LeRobot 0.6's bus uses) and Reboot (dynamixel_sdk's recovery
      from a hardware-error shutdown). Anything else gets Instruction Error (0x02); Bulk Read/Write,
      Reg Write/Action, Factory Reset and Fast Sync Read are not emulated (LeRobot uses none).
    - A full X-series control table per servo (LeRobot's ``X_SERIES_CONTROL_TABLE``, little-endian,
      Model_Number from ``MODEL_NUMBER_TABLE``, X-series factory defaults otherwise, except that the
      default chain is an assembled arm: IDs of ``DEFAULT_CHAIN`` at 1 Mbps). Read-only fields and
      EEPROM fields (address < 64) while torque is on answer Access Error (0x07); a write that does
      not cover whole fields, Data Length Error (0x05); a value outside a field's range, Data Range
      Error (0x04); a Goal_Position outside [Min_Position_Limit, Max_Position_Limit] in Position
      Control Mode, Data Limit Error (0x06, the SDK's ``ERRNUM_DATA_LIMIT``) and it is ignored (a
      Sync Write's has no status packet and is ignored too). Status_Return_Level and
      Return_Delay_Time (2 us a unit) are honoured, and so is Baud_Rate: a servo answers only while
      the port's speed (the pty's termios, which pyserial sets) is its own, so that LeRobot's
      ``setup_motor`` / ``scan_port`` baud-rate search works. With ``wire_timing=True`` the status
      packets' time on the wire at that speed (10 bits a byte) and their Return_Delay_Time are waited
      before they are written; off by default, as each sleep is a GIL hand-over in this process
      (a host thread spinning in the SDK's read loop makes it cost up to the 5 ms switch interval).
    - Position as on X-series: the shaft's actual position in ticks (4096 a turn) is
      ``mounting_offset + joint_angle * 4096 / (2 pi)`` (``mounting_offset`` per servo, 2048 by
      default: an uncalibrated servo reads 2048 at the MJCF's zero); Drive_Mode bit 0 (reverse)
      mirrors it about the half turn (actual = 4096 - shaft); Present_Position = actual +
      Homing_Offset, and a Goal_Position is read in the same frame. Torque on in a position mode
      (3, 4, 5): the joint's MuJoCo position actuator tracks the goal (ctrl = goal angle). Torque
      off, or a current/velocity/PWM mode, or a shutdown: the actuator gives no force (the arm is
      gravity-compensated and its joints damped, so a limp joint stays put) and the test moves the
      joint "by hand" with ``move_by_hand``. Enabling torque sets Goal_Position to the present
      position (the servo holds where it is, as X-series do). Present_Velocity, Moving,
      Realtime_Tick, Present_Temperature and Present_Input_Voltage are live.
    - Faults per servo: ``silence`` (no status packet at all), ``corrupt_next_status`` (a bad CRC
      in its next status packet(s)), ``set_hardware_error`` (Hardware_Error_Status bits; the ones
      in Shutdown, 0x34 by default, turn torque off as the firmware does; Reboot clears them), and
      for the whole port ``vanish_port`` (the pty master closed and the symlink removed, as a USB
      adapter pulled out).
    - Wire accounting (``traffic()``): bytes and packets each way, so a test can report traffic per
      control tick; ``wire_log`` keeps the last raw frames.

What is not
    Electrical timing below a packet (half-duplex turnaround, bus collisions: two servos with one
    ID both answer), multi-turn wrap-around and the Extended Position mode's turn counter, the
    velocity/acceleration profiles (MuJoCo's PD loop sets the motion), current and PWM, the
    indirect addresses above 146, EEPROM persistence across twins.

By hand
    ``python tests/twin/dynamixel.py --link /tmp/ttyCHOP`` runs the twin until Ctrl-C; then e.g.
    ``lerobot-calibrate --robot.type=... --robot.port=/tmp/ttyCHOP``. ``--help`` lists the options.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import select
import termios
import threading
import time
import traceback
import tty
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields

import mujoco
import numpy as np
from lerobot.motors.dynamixel.tables import (
    MODEL_NUMBER_TABLE,
    MODEL_OPERATING_MODES,
    X_SERIES_BAUDRATE_TABLE,
    X_SERIES_CONTROL_TABLE,
    X_SERIES_ENCODINGS_TABLE,
)

from lerobot_chopsticks.sim.env import ChopsticksEnv

try:  # the joint names' home: lerobot_chopsticks.layout (issue 30), formerly sim.scene
    from lerobot_chopsticks.layout import ARM_JOINTS, OPENING_JOINT
except ImportError:
    from lerobot_chopsticks.sim.scene import ARM_JOINTS, OPENING_JOINT


@dataclass(frozen=True)
class ServoSpec:
    """One servo of the chain: ``name`` is both its MJCF joint and its motor name on LeRobot's bus."""

    name: str
    id: int
    model: str


# The arm's servo chain, base to chopsticks: the hardware robot's default motor table keeps these
# ids, models and names (lerobot_chopsticks.robots.chopsticks_follower).
DEFAULT_CHAIN: tuple[ServoSpec, ...] = (
    ServoSpec("base_yaw", 1, "xm540-w270"),
    ServoSpec("shoulder_pitch", 2, "xm540-w270"),
    ServoSpec("elbow_pitch", 3, "xm430-w350"),
    ServoSpec("wrist_pitch", 4, "xm430-w350"),
    ServoSpec("wrist_yaw", 5, "xl430-w250"),
    ServoSpec("wrist_roll", 6, "xl430-w250"),
    ServoSpec(OPENING_JOINT, 7, "xl330-m288"),
)
assert tuple(s.name for s in DEFAULT_CHAIN) == (*ARM_JOINTS, OPENING_JOINT)

RESOLUTION = 4096  # ticks a turn
DEFAULT_MOUNTING_OFFSET = RESOLUTION // 2
BROADCAST_ID = 0xFE
HEADER = b"\xff\xff\xfd\x00"
MAX_PACKET_LENGTH = 1024  # the SDK's RXPACKET_MAX_LEN

# Instructions
INST_PING, INST_READ, INST_WRITE, INST_REBOOT = 0x01, 0x02, 0x03, 0x08
INST_STATUS, INST_SYNC_READ, INST_SYNC_WRITE = 0x55, 0x82, 0x83
# Status error byte (Protocol 2.0)
ERR_RESULT_FAIL, ERR_INSTRUCTION, ERR_CRC = 0x01, 0x02, 0x03
ERR_DATA_RANGE, ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_ACCESS = 0x04, 0x05, 0x06, 0x07
ERR_ALERT = 0x80
# Hardware_Error_Status bits (X-series)
HW_INPUT_VOLTAGE, HW_OVERHEATING, HW_ENCODER = 0x01, 0x04, 0x08
HW_ELECTRICAL_SHOCK, HW_OVERLOAD = 0x10, 0x20

CONTROL_TABLE = X_SERIES_CONTROL_TABLE
TABLE_SIZE = max(a + n for a, n in CONTROL_TABLE.values())
FIELD_AT = {addr: (name, size) for name, (addr, size) in CONTROL_TABLE.items()}
# Signed fields: LeRobot's encodings table, and the two trajectory fields it does not decode.
SIGNED = frozenset(X_SERIES_ENCODINGS_TABLE) | {"Velocity_Trajectory", "Position_Trajectory"}
EEPROM_END = 64
READ_ONLY = frozenset(
    {"Model_Number", "Model_Information", "Firmware_Version", "Registered_Instruction"}
    | {"Hardware_Error_Status", "Realtime_Tick", "Moving", "Moving_Status"}
    | {name for name, (addr, _) in CONTROL_TABLE.items() if addr >= CONTROL_TABLE["Present_PWM"][0]}
)
BAUD_OF_VALUE = {v: b for b, v in X_SERIES_BAUDRATE_TABLE.items()} | {7: 4_500_000}
POSITION_MODES = frozenset({3, 4, 5})
FIRMWARE_VERSION = 48
_TICKS_PER_RAD = RESOLUTION / (2 * math.pi)
# X-series velocity unit: 0.229 rev/min
_VELOCITY_PER_RAD_S = 60 / (2 * math.pi) / 0.229

# Ranges of the writable fields (X-series e-manual); a value outside gets Data Range Error.
FIELD_RANGES: dict[str, tuple[int, int]] = {
    "ID": (0, 252),
    "Baud_Rate": (0, 7),
    "Return_Delay_Time": (0, 254),
    "Drive_Mode": (0, 13),
    "Secondary_ID": (0, 255),
    "Protocol_Type": (1, 2),
    "Homing_Offset": (-1_044_479, 1_044_479),
    "Moving_Threshold": (0, 1023),
    "Temperature_Limit": (0, 100),
    "Max_Voltage_Limit": (0, 160),
    "Min_Voltage_Limit": (0, 160),
    "PWM_Limit": (0, 885),
    "Current_Limit": (0, 2047),
    "Acceleration_Limit": (0, 32767),
    "Velocity_Limit": (0, 1023),
    "Max_Position_Limit": (0, RESOLUTION - 1),
    "Min_Position_Limit": (0, RESOLUTION - 1),
    "Shutdown": (0, 0x3F),
    "Torque_Enable": (0, 1),
    "LED": (0, 1),
    "Status_Return_Level": (0, 2),
    "Bus_Watchdog": (0, 127),
    "Goal_PWM": (-885, 885),
    "Goal_Current": (-2047, 2047),
    "Goal_Velocity": (-1023, 1023),
    "Profile_Acceleration": (0, 32767),
    "Profile_Velocity": (0, 32767),
    "Goal_Position": (-1_048_575, 1_048_575),
}

# Factory defaults that differ by model: (Max_Voltage_Limit, Min_Voltage_Limit, input voltage,
# Current_Limit, Velocity_Limit, Temperature_Limit), voltages in 0.1 V.
_MODEL_DEFAULTS = {
    "xm540-w270": (160, 95, 120, 2047, 128, 80),
    "xm430-w350": (160, 95, 120, 1193, 200, 80),
    "xl430-w250": (140, 60, 111, 0, 265, 72),
    "xl330-m288": (70, 35, 50, 1750, 445, 70),
}
_GENERIC_DEFAULTS = (160, 95, 120, 1193, 200, 80)


def _crc_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else crc << 1
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc16(data: Iterable[int], crc: int = 0) -> int:
    """Dynamixel's CRC-16 (polynomial 0x8005, not reflected, initial 0), as dynamixel_sdk's updateCRC."""
    for byte in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Byte stuffing of a packet's instruction and parameters: FF FF FD -> FF FF FD FD."""
    return body.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def build_packet(dxl_id: int, body: bytes, *, corrupt_crc: bool = False) -> bytes:
    """A whole Protocol 2.0 packet: header, ID, length, stuffed ``body`` (instruction + params), CRC."""
    body = stuff(body)
    length = len(body) + 2
    packet = HEADER + bytes([dxl_id, length & 0xFF, length >> 8]) + body
    crc = crc16(packet) ^ (0x5A5A if corrupt_crc else 0)
    return packet + bytes([crc & 0xFF, crc >> 8])


def bus_motors(chain: Iterable[ServoSpec] = DEFAULT_CHAIN, norm_mode=None) -> dict:
    """LeRobot's motors dict for ``chain``: ``{name: Motor(id, model, norm_mode)}`` (DEGREES by default)."""
    from lerobot.motors import Motor, MotorNormMode

    mode = MotorNormMode.DEGREES if norm_mode is None else norm_mode
    return {s.name: Motor(s.id, s.model, mode) for s in chain}


@dataclass(frozen=True)
class WireStats:
    """Traffic on the bus: ``host_*`` from the host to the servos (instruction packets), ``servo_*``
    from the servos to the host (status packets); a difference of two snapshots is a WireStats."""

    host_bytes: int = 0
    host_packets: int = 0
    servo_bytes: int = 0
    servo_packets: int = 0

    def __sub__(self, other: WireStats) -> WireStats:
        return WireStats(*(getattr(self, f.name) - getattr(other, f.name) for f in fields(self)))


def _encode(name: str, value: int) -> bytes:
    size = CONTROL_TABLE[name][1]
    return int(value).to_bytes(size, "little", signed=name in SIGNED and value < 0)


class Servo:
    """One emulated X-series servo: its control table, its joint and its injected faults."""

    def __init__(self, spec: ServoSpec, mounting_offset: int, registers: Mapping[str, int] | None = None):
        self.spec = spec
        self.name = spec.name
        self.mounting_offset = int(mounting_offset)
        self.table = bytearray(TABLE_SIZE)
        self._defaults(registers or {})
        self.silent = False
        self.crc_faults = 0  # status packets still to send with a bad CRC (-1: all)

    def _defaults(self, registers: Mapping[str, int]) -> None:
        self.table[:] = bytes(TABLE_SIZE)
        vmax, vmin, vin, current, velocity, temp_limit = _MODEL_DEFAULTS.get(
            self.spec.model, _GENERIC_DEFAULTS
        )
        values = {
            "Model_Number": MODEL_NUMBER_TABLE[self.spec.model],
            "Firmware_Version": FIRMWARE_VERSION,
            "ID": self.spec.id,
            "Baud_Rate": X_SERIES_BAUDRATE_TABLE[1_000_000],
            "Return_Delay_Time": 250,
            "Operating_Mode": 3,
            "Secondary_ID": 255,
            "Protocol_Type": 2,
            "Moving_Threshold": 10,
            "Temperature_Limit": temp_limit,
            "Max_Voltage_Limit": vmax,
            "Min_Voltage_Limit": vmin,
            "PWM_Limit": 885,
            "Current_Limit": current,
            "Acceleration_Limit": 32767,
            "Velocity_Limit": velocity,
            "Max_Position_Limit": RESOLUTION - 1,
            "Min_Position_Limit": 0,
            "Shutdown": HW_OVERHEATING | HW_ELECTRICAL_SHOCK | HW_OVERLOAD,
            "Status_Return_Level": 2,
            "Velocity_I_Gain": 1920,
            "Velocity_P_Gain": 100,
            "Position_P_Gain": 800,
            "Goal_PWM": 885,
            "Goal_Current": current,
            "Present_Input_Voltage": vin,
            "Present_Temperature": 30,
        }
        unknown = set(registers) - set(CONTROL_TABLE)
        if unknown:
            raise KeyError(f"{self.name}: no such control-table fields {sorted(unknown)}")
        for name, value in {**values, **registers}.items():
            self.set(name, value)
        self.input_voltage = self.get("Present_Input_Voltage")

    def get(self, name: str) -> int:
        addr, size = CONTROL_TABLE[name]
        return int.from_bytes(self.table[addr : addr + size], "little", signed=name in SIGNED)

    def set(self, name: str, value: int) -> None:
        addr, size = CONTROL_TABLE[name]
        self.table[addr : addr + size] = _encode(name, value)

    @property
    def id(self) -> int:
        return self.get("ID")

    @property
    def torque(self) -> bool:
        return bool(self.get("Torque_Enable"))

    @property
    def hardware_error(self) -> int:
        return self.get("Hardware_Error_Status")

    @property
    def reversed(self) -> bool:
        return bool(self.get("Drive_Mode") & 1)

    @property
    def baudrate(self) -> int:
        return BAUD_OF_VALUE[self.get("Baud_Rate")]

    # Position frames: joint angle (rad) <-> shaft ticks <-> actual <-> present (+ Homing_Offset).
    def present_from_angle(self, angle: float) -> int:
        shaft = self.mounting_offset + angle * _TICKS_PER_RAD
        actual = RESOLUTION - shaft if self.reversed else shaft
        return round(actual) + self.get("Homing_Offset")

    def angle_from_position(self, position: int) -> float:
        actual = position - self.get("Homing_Offset")
        shaft = RESOLUTION - actual if self.reversed else actual
        return (shaft - self.mounting_offset) / _TICKS_PER_RAD


class DynamixelTwin:
    """The servo chain on a pty, its joints those of a ``ChopsticksEnv`` stepped in real time.

    Args:
        chain: the servos (``DEFAULT_CHAIN``); each ``name`` must be a joint with a position actuator.
        task, seed, env_kwargs: the scene, ``ChopsticksEnv(task, **env_kwargs).reset(seed=seed)``.
        mounting_offsets: shaft ticks at each joint's zero angle, by name (default 2048 each).
        registers: initial control-table values by servo name, e.g. a factory-fresh servo
            ``{"elbow_pitch": {"ID": 1, "Baud_Rate": 1}}``; EEPROM values as the servo keeps them.
        link: a symlink to create to the pty's slave (e.g. ``/tmp/ttyCHOP``), removed at stop.
        realtime: step the physics in a thread to follow wall-clock time; else ``advance()`` does.
        wire_timing: wait the status packets' time on the wire (10 bits a byte at the port's
            speed) plus their Return_Delay_Time before writing them (default off).

    Use ``with DynamixelTwin() as twin:`` (or ``start()`` / ``stop()``) and open ``twin.port``.
    """

    def __init__(
        self,
        chain: Iterable[ServoSpec] = DEFAULT_CHAIN,
        *,
        task: str = "cube",
        seed: int = 0,
        env_kwargs: Mapping | None = None,
        mounting_offsets: Mapping[str, int] | None = None,
        registers: Mapping[str, Mapping[str, int]] | None = None,
        link: str | os.PathLike | None = None,
        realtime: bool = True,
        wire_timing: bool = False,
        log_frames: int = 64,
    ):
        self.chain = tuple(chain)
        mounting_offsets = dict(mounting_offsets or {})
        registers = dict(registers or {})
        names = {s.name for s in self.chain}
        unknown = (set(mounting_offsets) | set(registers)) - names
        if unknown:
            raise KeyError(f"no servos named {sorted(unknown)} in the chain {sorted(names)}")
        self.env = ChopsticksEnv(task, **dict(env_kwargs or {}))
        self.model, self.data = self.env.model, self.env.data
        self.seed = seed
        self.realtime = realtime
        self.wire_timing = wire_timing
        self.servos: dict[str, Servo] = {
            s.name: Servo(s, mounting_offsets.get(s.name, DEFAULT_MOUNTING_OFFSET), registers.get(s.name))
            for s in self.chain
        }
        name2id = mujoco.mj_name2id
        self._qpos: dict[str, int] = {}
        self._dof: dict[str, int] = {}
        self._actuator: dict[str, int] = {}
        for s in self.chain:
            joint = name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, s.name)
            actuator = name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, s.name)
            if joint < 0 or actuator < 0:
                raise KeyError(f"the MJCF has no joint and position actuator named {s.name!r}")
            self._qpos[s.name] = int(self.model.jnt_qposadr[joint])
            self._dof[s.name] = int(self.model.jnt_dofadr[joint])
            self._actuator[s.name] = actuator
        self._gains = {
            n: (self.model.actuator_gainprm[a, 0], self.model.actuator_biasprm[a, 1:3].copy())
            for n, a in self._actuator.items()
        }

        self._lock = threading.RLock()  # the physics, the servos' registers and the counters
        self._life = threading.Lock()  # start / stop
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._master: int | None = None
        self._slave: int | None = None
        self.port: str | None = None
        self.link = os.fspath(link) if link is not None else None
        self.vanished = False
        self.errors: list[str] = []  # tracebacks of the twin's own failures while serving a packet
        self._inbuf = bytearray()
        self._stats = {f.name: 0 for f in fields(WireStats)}
        self.wire_log: deque[tuple[str, bytes]] = deque(maxlen=log_frames)  # ("host"|"servo", frame)
        self.steps = 0  # physics steps since the last reset
        self.lag = 0.0  # s, wall-clock time the physics is behind, after its last catch-up
        self.max_lag = 0.0
        self._held = 0
        self._phase = 0  # physics steps into the current 100 Hz control period
        self.reset(seed)

    # ----------------------------------------------------------------------------- life
    def start(self) -> DynamixelTwin:
        with self._life:
            if self._threads:
                return self
            self._master, self._slave = os.openpty()
            tty.setraw(self._slave)  # no echo nor line editing before pyserial configures it
            self.port = os.ttyname(self._slave)
            if self.link:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.link)
                os.symlink(self.port, self.link)
            self._stop.clear()
            self.vanished = False
            self._threads = [threading.Thread(target=self._wire_loop, name="dxl-twin-wire", daemon=True)]
            if self.realtime:
                self._threads.append(
                    threading.Thread(target=self._physics_loop, name="dxl-twin-physics", daemon=True)
                )
            for t in self._threads:
                t.start()
            return self

    def stop(self) -> None:
        with self._life:
            self._stop.set()
            for t in self._threads:
                t.join(timeout=5)
            self._threads = []
            self._close_port()

    def __enter__(self) -> DynamixelTwin:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _close_port(self) -> None:
        with self._lock:
            for fd in (self._master, self._slave):
                if fd is not None:
                    with contextlib.suppress(OSError):
                        os.close(fd)
            self._master = self._slave = None
            if self.link and os.path.islink(self.link):
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.link)

    # ----------------------------------------------------------------------------- physics
    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        """Reset the scene (``env.reset``: home pose, object placement) and hold every servo there."""
        with self._lock:
            self.env.reset(seed=self.seed if seed is None else seed, options=options)
            self.steps = self._phase = self._held = 0
            self._t0 = time.perf_counter()
            for servo in self.servos.values():
                servo.set("Goal_Position", self._present(servo))
                self._apply(servo)

    def advance(self, seconds: float) -> None:
        """Step the physics by ``seconds`` (whole steps) at once; for ``realtime=False``."""
        self._step_to(self.steps + round(seconds / self.model.opt.timestep))

    def _step_to(self, target: int) -> None:
        while self.steps < target and not self._stop.is_set():
            with self._lock:
                n = min(target - self.steps, self.env.substeps - self._phase)
                mujoco.mj_step(self.model, self.data, nstep=n)
                self.steps += n
                self._phase += n
                if self._phase == self.env.substeps:  # one 100 Hz control period: the success check
                    self._phase = 0
                    self._held = self._held + 1 if self.env._object_held() else 0

    def _physics_loop(self) -> None:
        dt = self.model.opt.timestep
        while not self._stop.is_set():
            with self._lock:
                t0 = self._t0
            now = time.perf_counter()
            self._step_to(int((now - t0) / dt))  # whole steps: catch up to wall-clock time
            with self._lock:
                if self._t0 != t0:  # reset meanwhile
                    continue
                self.lag = time.perf_counter() - t0 - self.steps * dt
                self.max_lag = max(self.max_lag, self.lag)
                wake = t0 + (self.steps + 1) * dt
            time.sleep(max(0.0, wake - time.perf_counter()))

    @property
    def sim_time(self) -> float:
        return self.steps * self.model.opt.timestep

    @property
    def is_success(self) -> bool:
        """The sim's own success: the object held in the air (``env._object_held``) for HOLD_TIME."""
        return self._held >= self.env._hold_steps

    @property
    def object_pos(self) -> np.ndarray:
        with self._lock:
            return self.env.object_pos

    def joint_angles(self) -> dict[str, float]:
        """The joints' present angles (rad), by servo name."""
        with self._lock:
            return {n: float(self.data.qpos[a]) for n, a in self._qpos.items()}

    def move_by_hand(self, angles: Mapping[str, float]) -> None:
        """Put limp joints at ``angles`` (rad), as the person calibrating does; a torqued one raises."""
        with self._lock:
            for name, angle in angles.items():
                servo = self.servos[name]
                if self._driven(servo):
                    raise RuntimeError(f"{name}: torque is on, the servo holds its goal against the hand")
                low, high = self.model.jnt_range[self.model.actuator_trnid[self._actuator[name], 0]]
                if not low <= angle <= high:
                    raise ValueError(f"{name}: {angle} rad is outside the joint's range [{low}, {high}]")
                self.data.qpos[self._qpos[name]] = angle
                self.data.qvel[self._dof[name]] = 0.0
            mujoco.mj_forward(self.model, self.data)

    def _driven(self, servo: Servo) -> bool:
        return (
            servo.torque
            and servo.get("Operating_Mode") in POSITION_MODES
            and not servo.hardware_error & servo.get("Shutdown")
        )

    def _apply(self, servo: Servo) -> None:
        """The servo's registers -> its actuator: tracking the goal, or no force at all."""
        a = self._actuator[servo.name]
        if self._driven(servo):
            kp, bias = self._gains[servo.name]
            self.model.actuator_gainprm[a, 0] = kp
            self.model.actuator_biasprm[a, 1:3] = bias
            self.data.ctrl[a] = servo.angle_from_position(servo.get("Goal_Position"))
        else:
            self.model.actuator_gainprm[a, 0] = 0.0
            self.model.actuator_biasprm[a, 1:3] = 0.0

    def _present(self, servo: Servo) -> int:
        return servo.present_from_angle(float(self.data.qpos[self._qpos[servo.name]]))

    def _refresh(self, servo: Servo) -> None:
        """The live registers, from the physics now."""
        velocity = round(float(self.data.qvel[self._dof[servo.name]]) * _VELOCITY_PER_RAD_S)
        velocity = -velocity if servo.reversed else velocity
        present = self._present(servo)
        servo.set("Present_Position", present)
        servo.set("Present_Velocity", velocity)
        servo.set("Velocity_Trajectory", velocity)
        servo.set("Position_Trajectory", servo.get("Goal_Position"))
        servo.set("Moving", int(abs(velocity) > servo.get("Moving_Threshold")))
        servo.set("Realtime_Tick", round(self.sim_time * 1000) % 32768)
        hw = servo.hardware_error
        servo.set("Present_Temperature", servo.get("Temperature_Limit") + 5 if hw & HW_OVERHEATING else 30)
        servo.set(
            "Present_Input_Voltage",
            servo.get("Min_Voltage_Limit") - 5 if hw & HW_INPUT_VOLTAGE else servo.input_voltage,
        )

    # ----------------------------------------------------------------------------- faults
    def servo(self, motor: str | int) -> Servo:
        """A servo by name or by its present ID."""
        if isinstance(motor, str):
            return self.servos[motor]
        for servo in self.servos.values():
            if servo.id == motor:
                return servo
        raise KeyError(f"no servo with ID {motor}")

    def silence(self, motor: str | int, silent: bool = True) -> None:
        """The servo stops answering (no status packet) until ``silence(motor, False)``."""
        with self._lock:
            self.servo(motor).silent = silent

    def corrupt_next_status(self, motor: str | int, count: int = 1) -> None:
        """The servo's next ``count`` status packets carry a bad CRC (``count=-1``: all, until 0)."""
        with self._lock:
            self.servo(motor).crc_faults = count

    def set_hardware_error(self, motor: str | int, bits: int) -> None:
        """Set Hardware_Error_Status (``HW_*`` bits; 0 clears it): every status packet of the servo
        then carries the Alert bit, and bits in its Shutdown register turn its torque off."""
        with self._lock:
            servo = self.servo(motor)
            servo.set("Hardware_Error_Status", bits)
            if bits & servo.get("Shutdown"):
                servo.set("Torque_Enable", 0)
            self._apply(servo)

    def vanish_port(self) -> None:
        """The port disappears, as a USB adapter pulled out: the pty master is closed, the link removed."""
        with self._lock:
            self.vanished = True
            self._close_port()

    # ----------------------------------------------------------------------------- accounting
    def traffic(self) -> WireStats:
        with self._lock:
            return WireStats(**self._stats)

    def reset_traffic(self) -> None:
        with self._lock:
            self._stats = dict.fromkeys(self._stats, 0)

    # ----------------------------------------------------------------------------- the wire
    def _port_baudrate(self) -> int | None:
        try:
            speed = termios.tcgetattr(self._slave)[5]
        except (termios.error, TypeError, OSError):
            return None
        return _BAUD_OF_SPEED.get(speed)

    def _wire_loop(self) -> None:
        while not self._stop.is_set():
            master = self._master
            if master is None:
                return
            try:
                ready, _, _ = select.select([master], [], [], 0.05)
                if not ready:
                    continue
                chunk = os.read(master, 4096)
            except OSError:
                if self._master is None:
                    return
                time.sleep(0.01)  # no slave open (EIO): nothing to read
                continue
            self._inbuf += chunk
            for frame in self._frames():
                try:
                    replies = self._handle(frame)
                except Exception:  # a bug of the twin: keep serving, and let the test see it
                    self.errors.append(traceback.format_exc())
                    continue
                self._send(replies)

    def _frames(self) -> Iterable[bytes]:
        buf = self._inbuf
        while True:
            start = buf.find(HEADER)
            if start < 0:
                del buf[: max(0, len(buf) - 3)]
                return
            del buf[:start]
            if len(buf) < 7:
                return
            length = buf[5] | buf[6] << 8
            if length < 3 or length > MAX_PACKET_LENGTH:
                del buf[:1]
                continue
            if len(buf) < 7 + length:
                return
            frame = bytes(buf[: 7 + length])
            del buf[: 7 + length]
            yield frame

    def _send(self, replies: list[tuple[float, bytes]]) -> None:
        """Write one instruction's status packets together, after their summed wire time: one sleep
        and one write (each sleep is a GIL hand-over, slow while the host's SDK spins on its reads)."""
        if not replies:
            return
        delay = sum(d for d, _ in replies)
        if delay >= 2e-4:
            time.sleep(delay)
        master = self._master
        if master is None:
            return
        view = memoryview(b"".join(p for _, p in replies))
        try:
            while view:
                view = view[os.write(master, view) :]
        except OSError:
            return

    def _handle(self, frame: bytes) -> list[tuple[float, bytes]]:
        """One instruction packet -> the status packets to write, each after its delay (s)."""
        with self._lock:
            self._stats["host_bytes"] += len(frame)
            self._stats["host_packets"] += 1
            self.wire_log.append(("host", frame))
            dxl_id = frame[4]
            crc_ok = crc16(frame[:-2]) == (frame[-2] | frame[-1] << 8)
            body = unstuff(frame[7:-2])
            baud = self._port_baudrate()
            on_bus = [
                s for s in self.servos.values() if not s.silent and (baud is None or s.baudrate == baud)
            ]
            on_bus.sort(key=lambda s: s.id)
            replies: list[tuple[float, bytes]] = []
            if not body:
                return replies
            inst, params = body[0], body[1:]
            if dxl_id == BROADCAST_ID:
                if not crc_ok:
                    return replies
                if inst == INST_PING:
                    for servo in on_bus:
                        self._reply(replies, servo, 0, self._ping_params(servo), baud)
                elif inst == INST_SYNC_READ and len(params) >= 4:
                    addr, length = params[0] | params[1] << 8, params[2] | params[3] << 8
                    by_id = {s.id: s for s in on_bus}
                    for target in params[4:]:
                        servo = by_id.get(target)
                        if servo is not None and servo.get("Status_Return_Level") >= 1:
                            err, data = self._read(servo, addr, length)
                            self._reply(replies, servo, err, data, baud)
                elif inst == INST_SYNC_WRITE and len(params) >= 4:
                    addr, length = params[0] | params[1] << 8, params[2] | params[3] << 8
                    by_id = {s.id: s for s in on_bus}
                    data = params[4:]
                    for i in range(0, len(data) - length, length + 1):
                        servo = by_id.get(data[i])
                        if servo is not None:
                            self._write(servo, addr, data[i + 1 : i + 1 + length])
                return replies
            servo = next((s for s in on_bus if s.id == dxl_id), None)
            if servo is None:
                return replies
            level = servo.get("Status_Return_Level")
            if not crc_ok:
                if level >= 2:
                    self._reply(replies, servo, ERR_CRC, b"", baud)
                return replies
            if inst == INST_PING:
                self._reply(replies, servo, 0, self._ping_params(servo), baud)
            elif inst == INST_READ:
                if len(params) != 4:
                    err, data = ERR_DATA_LENGTH, b""
                else:
                    err, data = self._read(servo, params[0] | params[1] << 8, params[2] | params[3] << 8)
                if level >= 1:
                    self._reply(replies, servo, err, data, baud)
            elif inst == INST_WRITE:
                old_id = servo.id  # the status comes from the addressed ID, even when ID is written
                err = (
                    ERR_DATA_LENGTH
                    if len(params) < 3
                    else self._write(servo, params[0] | params[1] << 8, params[2:])
                )
                if level >= 2:
                    self._reply(replies, servo, err, b"", baud, reply_id=old_id)
            elif inst == INST_REBOOT:
                if level >= 2:
                    self._reply(replies, servo, 0, b"", baud)
                self._reboot(servo)
            elif level >= 2:
                self._reply(replies, servo, ERR_INSTRUCTION, b"", baud)
            return replies

    def _ping_params(self, servo: Servo) -> bytes:
        return _encode("Model_Number", servo.get("Model_Number")) + bytes([servo.get("Firmware_Version")])

    def _reply(
        self, replies, servo: Servo, err: int, params: bytes, baud, reply_id: int | None = None
    ) -> None:
        if servo.hardware_error:
            err |= ERR_ALERT
        corrupt = servo.crc_faults != 0
        if servo.crc_faults > 0:
            servo.crc_faults -= 1
        packet = build_packet(
            servo.id if reply_id is None else reply_id,
            bytes([INST_STATUS, err]) + params,
            corrupt_crc=corrupt,
        )
        self._stats["servo_bytes"] += len(packet)
        self._stats["servo_packets"] += 1
        self.wire_log.append(("servo", packet))
        delay = 0.0
        if self.wire_timing:
            delay = servo.get("Return_Delay_Time") * 2e-6 + len(packet) * 10 / (baud or 1_000_000)
        replies.append((delay, packet))

    def _read(self, servo: Servo, addr: int, length: int) -> tuple[int, bytes]:
        if length == 0 or addr + length > TABLE_SIZE:
            return ERR_ACCESS, b""
        self._refresh(servo)
        return 0, bytes(servo.table[addr : addr + length])

    def _write(self, servo: Servo, addr: int, data: bytes) -> int:
        """A write's checks and effects; the error number (0 when written)."""
        end = addr + len(data)
        if end > TABLE_SIZE:
            return ERR_ACCESS
        values: dict[str, int] = {}
        a = addr
        while a < end:
            if a not in FIELD_AT:
                return ERR_ACCESS
            name, size = FIELD_AT[a]
            if a + size > end:
                return ERR_DATA_LENGTH
            values[name] = int.from_bytes(data[a - addr : a - addr + size], "little", signed=name in SIGNED)
            a += size
        for name, value in values.items():
            if name in READ_ONLY:
                return ERR_ACCESS
            if CONTROL_TABLE[name][0] < EEPROM_END and servo.torque:
                return ERR_ACCESS
            low, high = FIELD_RANGES.get(name, (-(2**31), 2**32))
            if not low <= value <= high:
                return ERR_DATA_RANGE
        if (
            "Operating_Mode" in values
            and values["Operating_Mode"] not in MODEL_OPERATING_MODES[servo.spec.model]
        ):
            return ERR_DATA_RANGE
        if "Goal_Position" in values and servo.get("Operating_Mode") == 3:
            low = values.get("Min_Position_Limit", servo.get("Min_Position_Limit"))
            high = values.get("Max_Position_Limit", servo.get("Max_Position_Limit"))
            if not low <= values["Goal_Position"] <= high:
                return ERR_DATA_LIMIT
        torque_on = values.get("Torque_Enable") == 1 and not servo.torque
        for name, value in values.items():
            servo.set(name, value)
        if servo.hardware_error & servo.get("Shutdown"):
            servo.set("Torque_Enable", 0)  # a shut-down servo stays off until a reboot
        elif torque_on:
            servo.set("Goal_Position", self._present(servo))  # hold where it is
        self._apply(servo)
        return 0

    def _reboot(self, servo: Servo) -> None:
        eeprom = bytes(servo.table[:EEPROM_END])
        crc_faults, silent = servo.crc_faults, servo.silent
        servo._defaults({})
        servo.table[:EEPROM_END] = eeprom
        servo.crc_faults, servo.silent = crc_faults, silent
        servo.set("Goal_Position", self._present(servo))
        self._apply(servo)


def _speeds() -> dict[int, int]:
    speeds = {}
    for name in dir(termios):
        if name.startswith("B") and name[1:].isdigit():
            speeds[getattr(termios, name)] = int(name[1:])
    return speeds


_BAUD_OF_SPEED = _speeds()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--link", help="symlink to the pty's slave, e.g. /tmp/ttyCHOP")
    parser.add_argument("--task", default="cube")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--mounting-offset",
        type=int,
        default=DEFAULT_MOUNTING_OFFSET,
        help="shaft ticks at every joint's zero angle",
    )
    parser.add_argument("--wire-timing", action="store_true", help="wait each reply's time on the wire")
    parser.add_argument("--report", type=float, default=5.0, help="seconds between status lines (0: none)")
    args = parser.parse_args(argv)
    offsets = dict.fromkeys((s.name for s in DEFAULT_CHAIN), args.mounting_offset)
    twin = DynamixelTwin(
        task=args.task,
        seed=args.seed,
        mounting_offsets=offsets,
        link=args.link,
        wire_timing=args.wire_timing,
    )
    with twin:
        print(f"Dynamixel twin on {twin.port}" + (f" (link {twin.link})" if twin.link else ""), flush=True)
        for s in DEFAULT_CHAIN:
            print(f"  id {s.id} {s.model:<11} {s.name}")
        print("Ctrl-C to stop.", flush=True)
        try:
            last = twin.traffic()
            while True:
                time.sleep(args.report or 3600)
                if args.report:
                    now = twin.traffic()
                    d = now - last
                    last = now
                    print(
                        f"t={twin.sim_time:.1f}s lag={twin.lag * 1000:.1f}ms (max {twin.max_lag * 1000:.1f}) "
                        f"host->servo {d.host_packets} pkt {d.host_bytes} B, servo->host {d.servo_packets} pkt "
                        f"{d.servo_bytes} B, success={twin.is_success}",
                        flush=True,
                    )
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()
