"""The real chopstick robot: Dynamixel servos on LeRobot's bus, the simulation's kinematics and IK.

One IK, two backends: the target pose of an action goes through the same clamps and IK as in the
simulation (``Kinematics.joint_targets``, Pinocchio over the robot's MJCF), the state through the
same forward kinematics (``Kinematics.state``); only the joints are servos here.

- ``connect()``: LeRobot's handshake (every servo answers with its model number), calibration
  when the servos' does not match the robot's file, position mode, torque on.
- ``calibrate()`` (also ``lerobot-calibrate``): with torque off, the operator puts every joint at
  its zero angle (the MJCF's zero pose); each servo's homing offset makes it read half a turn
  (2047) there, and its position limits are the MJCF's joint range.
- ``get_observation()``: the servos' positions -> joint angles -> the 11-D state; the object's
  position from motion capture, NaN while it is not tracked (never a made-up position).
- ``send_action()``: the 8-D target pose -> joint targets from the present angles, each cut to
  ``max_joint_step`` -> ``Goal_Position``. With no action the servos hold their last goal, at
  most one step from where the arm was: the arm stops and stays; the next action moves on from
  where it is (no jump after a pause).
- Any error in a read or a write turns the torque off and raises naming the servos at fault (no
  answer, or the servo's own Hardware_Error_Status bits).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import time
from functools import cached_property

import numpy as np
from lerobot.cameras import make_cameras_from_configs
from lerobot.lerobot_types import RobotAction, RobotObservation
from lerobot.robots.robot import Robot
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_chopsticks.devices import pose_target
from lerobot_chopsticks.layout import (
    ACTION_NAMES,
    ARM_JOINTS,
    OPENING_JOINT,
    POSE,
    STATE_NAMES,
    action_hw_features,
    observation_hw_features,
)

from .config_chopsticks_follower import ChopsticksFollowerConfig

logger = logging.getLogger(__name__)

JOINTS = (*ARM_JOINTS, OPENING_JOINT)
ZERO_TICKS = 2047  # LeRobot's half turn: a calibrated servo reads this at its joint's zero angle
# Hardware_Error_Status bits of X-series servos (their e-Manual); the status packets of a servo
# with any of them set carry the alert bit.
HARDWARE_ERRORS = {
    0x01: "input voltage out of range",
    0x04: "overheating",
    0x08: "motor encoder error",
    0x10: "electrical shock",
    0x20: "overloaded",
}
# send_action starts from the positions get_observation read this recently (s), else reads them.
OBSERVATION_REUSE_S = 0.015
LATE_REPLY_S = 0.01  # longer than a chain's replies to one instruction take at 1 Mbps
TRANSACTION_TRIES = 3
FAULT_CHECK_EVERY = 50  # actions between two reads of every servo's Hardware_Error_Status (0.5 s)


class ChopsticksFollower(Robot):
    config_class = ChopsticksFollowerConfig
    name = "chopsticks_follower"

    def __init__(self, config: ChopsticksFollowerConfig):
        from lerobot.motors import Motor, MotorNormMode
        from lerobot.motors.dynamixel import DynamixelMotorsBus

        super().__init__(config)
        self.config = config
        servos = config.motors
        self.bus = DynamixelMotorsBus(
            port=config.port,
            motors={j: Motor(servos[j].id, servos[j].model, MotorNormMode.DEGREES) for j in JOINTS},
            calibration=self.calibration,
        )
        self._direction = np.array([servos[j].direction for j in JOINTS], dtype=np.float64)
        resolution = np.array([self.bus.model_resolution_table[servos[j].model] for j in JOINTS])
        self._ticks_per_rad = resolution / (2 * math.pi)
        self.cameras = make_cameras_from_configs(config.cameras)
        self.kinematics = None  # the MJCF's Pinocchio model, built at connect()
        self.tracker = None  # NatNetRigidBodySource while connected with tracking
        self._object_lost = False
        self._last_action_at: float | None = None
        self._observed: tuple[float, dict[str, int]] = (-math.inf, {})  # (when, positions) last read
        self._actions = 0

    @cached_property
    def observation_features(self) -> dict[str, type | tuple]:
        features = observation_hw_features(None)
        for name, camera in self.config.cameras.items():
            features[name] = (camera.height, camera.width, 3)
        return features

    @cached_property
    def action_features(self) -> dict[str, type]:
        return action_hw_features()

    @property
    def is_connected(self) -> bool:
        return self.bus.is_connected and all(camera.is_connected for camera in self.cameras.values())

    @property
    def is_calibrated(self) -> bool:
        return self.bus.is_calibrated

    # ----------------------------------------------------------------------------- joints <-> ticks
    def angles(self, ticks: dict[str, int]) -> np.ndarray:
        """The joint angles (7,) (rad, the MJCF's) of the servos' positions."""
        raw = np.array([ticks[j] for j in JOINTS], dtype=np.float64)
        return self._direction * (raw - ZERO_TICKS) / self._ticks_per_rad

    def ticks(self, angles: np.ndarray) -> dict[str, int]:
        """The servos' positions of joint angles (7,)."""
        raw = np.rint(ZERO_TICKS + self._direction * np.asarray(angles) * self._ticks_per_rad)
        return dict(zip(JOINTS, raw.astype(int).tolist(), strict=True))

    def _limits(self) -> dict[str, tuple[int, int]]:
        """Each servo's position limits: its joint's range in the MJCF."""
        lower = [*self.kinematics.lower, self.kinematics.opening_limits[0]]
        upper = [*self.kinematics.upper, self.kinematics.opening_limits[1]]
        low, high = self.ticks(np.array(lower)), self.ticks(np.array(upper))
        return {j: (min(low[j], high[j]), max(low[j], high[j])) for j in JOINTS}

    # ----------------------------------------------------------------------------- connection
    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        from lerobot_chopsticks.sim.kinematics import Kinematics
        from lerobot_chopsticks.sim.scene import ROBOT_XML

        self.kinematics = Kinematics(mjcf=self.config.mjcf or ROBOT_XML)
        self._connect_bus()
        if not self.is_calibrated and calibrate:
            logger.info(f"{self}: the servos' calibration does not match {self.calibration_fpath}")
            self.calibrate()
        self.configure()
        for camera in self.cameras.values():
            camera.connect()
        if self.config.tracking is not None:
            from lerobot_chopsticks.tracking.natnet_source import NatNetRigidBodySource

            self.tracker = NatNetRigidBodySource(self.config.tracking)
            self.tracker.connect()
            self.tracker.latest(self.config.object_body)  # an unknown name fails here, listing the known
        self._last_action_at = None
        logger.info(f"{self} connected on {self.config.port}.")

    def _connect_bus(self) -> None:
        """LeRobot's connect and handshake (one ping per servo), tried a second time after the late
        replies are dropped: a servo that missed its one ping fails the handshake."""
        try:
            self.bus.connect()
        except RuntimeError as error:  # the handshake's missing or wrong servos
            logger.warning(f"{self}: {str(error).strip().splitlines()[0]} trying once more")
            self._drop_late_replies()
            self.bus.port_handler.closePort()
            self.bus.connect()

    def calibrate(self) -> None:
        from lerobot.motors import MotorCalibration

        self.bus.disable_torque()
        self._set_position_mode()
        if self.calibration:
            answer = input(
                f"Press ENTER to write the calibration file of '{self.id}' to the servos, or type 'c' "
                "and press ENTER to calibrate again: "
            )
            if answer.strip().lower() != "c":
                self.bus.write_calibration(self.calibration)
                return
        input(
            f"Torque is off. Put every joint of {self} at its zero angle (the pose of the MJCF with "
            "every joint at 0, the chopsticks closed) and press ENTER..."
        )
        homings = self.bus.set_half_turn_homings()
        limits = self._limits()
        self.calibration = {
            j: MotorCalibration(
                id=self.bus.motors[j].id,
                drive_mode=0,
                homing_offset=homings[j],
                range_min=limits[j][0],
                range_max=limits[j][1],
            )
            for j in JOINTS
        }
        self.bus.write_calibration(self.calibration)
        self._save_calibration()
        logger.info(f"{self}: calibration saved to {self.calibration_fpath}")

    def _set_position_mode(self) -> None:
        """Position mode on the arm's servos (the mode whose position limits the servo enforces
        itself); current-based position on the chopsticks', so that a squeeze is force-limited, as
        LeRobot's arms do with their grippers."""
        from lerobot.motors.dynamixel import OperatingMode

        for joint in ARM_JOINTS:
            self.bus.write("Operating_Mode", joint, OperatingMode.POSITION.value)
        self.bus.write("Operating_Mode", OPENING_JOINT, OperatingMode.CURRENT_POSITION.value)

    def configure(self) -> None:
        with self.bus.torque_disabled():
            self.bus.configure_motors()
            self._set_position_mode()
        # Hold where the arm is when the torque comes on.
        self.bus.sync_write("Goal_Position", self._read_positions(), normalize=False)
        self.bus.enable_torque()

    @check_if_not_connected
    def disconnect(self) -> None:
        """Torque off (``disable_torque_on_disconnect``) and close the port, whatever the bus's state:
        a servo that does not take the torque-off is logged as an error, not raised, so that the
        port still closes and LeRobot's loop still finalises its dataset."""
        faults, still_on = [], []
        if self.config.disable_torque_on_disconnect:
            faults, answering = self._faults()
            still_on = self._torque_off(answering)
        with contextlib.suppress(Exception):  # a vanished port's termios error included
            self.bus.port_handler.closePort()
        self.bus.port_handler.is_open = False
        for camera in self.cameras.values():
            camera.disconnect()
        if self.tracker is not None:
            self.tracker.disconnect()
            self.tracker = None
        if still_on:
            logger.error(f"{self}: torque may still be on for {still_on}; " + "; ".join(faults))
        logger.info(f"{self} disconnected.")

    def setup_motors(self) -> None:
        for joint in reversed(JOINTS):
            input(f"Connect the controller board to the '{joint}' servo only and press ENTER.")
            self.bus.setup_motor(joint)
            print(f"'{joint}' servo id set to {self.bus.motors[joint].id}")

    # ----------------------------------------------------------------------------- the loop
    def _drop_late_replies(self) -> None:
        """Wait for the replies still in flight and drop them: the SDK flushes only its output before
        an instruction, and a late status packet left in the input would be read as the answer to
        the next one (a servo's Present_Position taken for its Hardware_Error_Status)."""
        time.sleep(LATE_REPLY_S)
        self.bus.port_handler.ser.reset_input_buffer()

    def _retried(self, transaction):
        """``transaction()``, tried again after :meth:`_drop_late_replies` while it fails, up to
        ``TRANSACTION_TRIES`` times (a status packet missed once is noise; that often, a fault)."""
        for _ in range(TRANSACTION_TRIES - 1):
            try:
                return transaction()
            except Exception:
                self._drop_late_replies()
        return transaction()

    def _read_positions(self) -> dict[str, int]:
        positions = self._retried(lambda: self.bus.sync_read("Present_Position", normalize=False))
        self._observed = (time.monotonic(), positions)
        return positions

    def _present_positions(self) -> dict[str, int]:
        """The positions get_observation just read (LeRobot's loops observe, then act), else new ones."""
        read_at, positions = self._observed
        return positions if time.monotonic() - read_at < OBSERVATION_REUSE_S else self._read_positions()

    def _object_position(self) -> np.ndarray:
        """The tracked object's centre in the robot base frame; NaN when unknown (logged once a loss)."""
        if self.tracker is None:
            return np.full(3, np.nan)
        pose = self.tracker.latest(self.config.object_body)
        if pose.stale:
            if not self._object_lost:
                logger.warning(
                    f"{self}: the object '{self.config.object_body}' is not tracked ({pose.reason}); "
                    "its position is observed as NaN until it is"
                )
            self._object_lost = True
            return np.full(3, np.nan)
        if self._object_lost:
            logger.info(f"{self}: the object '{self.config.object_body}' is tracked again")
            self._object_lost = False
        return np.asarray(pose.position, dtype=np.float64)

    @check_if_not_connected
    def get_observation(self) -> RobotObservation:
        try:
            q = self.angles(self._read_positions())
        except Exception as error:
            self._fail("reading the servos' positions", error)
        state = self.kinematics.state(q[:6], q[6], self._object_position())
        observation: RobotObservation = dict(zip(STATE_NAMES, state.tolist(), strict=True))
        for name, camera in self.cameras.items():
            observation[name] = camera.read_latest()
        return observation

    @check_if_not_connected
    def send_action(self, action: RobotAction) -> RobotAction:
        """Move towards the target pose (at most ``max_joint_step`` per joint); return the target
        as applied: as given (the workspace clamps are the simulation's), or, where a joint was cut,
        the pose of the joint targets sent."""
        target = self._target_from(action)
        now = time.monotonic()
        if self._last_action_at is not None and now - self._last_action_at > self.config.hold_after_s:
            logger.warning(f"{self}: held for {now - self._last_action_at:.2f} s without an action")
        self._last_action_at = now
        try:
            q = self.angles(self._present_positions())
            q_target, opening, _, _ = self.kinematics.joint_targets(target, q[:6])
            # The arm's step scaled down as a whole (not each joint clipped), so the tip keeps its
            # direction. The opening is not limited: a grasp commands it below the object's width
            # to squeeze, so it stays away from its target (its servo limits the force instead).
            largest = np.abs(q_target - q[:6]).max()
            scale = min(1.0, self.config.max_joint_step / largest) if largest > 0 else 1.0
            goal = np.append(q[:6] + (q_target - q[:6]) * scale, opening)
            self.bus.sync_write("Goal_Position", self.ticks(goal), normalize=False)
            self._actions += 1
            if self._actions % FAULT_CHECK_EVERY == 0:
                self._check_hardware_errors()
        except Exception as error:
            self._fail("commanding the servos", error)
        if scale < 1.0:  # cut: the pose the arm is sent to instead
            target = self.kinematics.state(goal[:6], goal[6], np.zeros(3))[POSE]
        return dict(zip(ACTION_NAMES, target.tolist(), strict=True))

    def _target_from(self, action: RobotAction) -> np.ndarray:
        target = pose_target(self, action, self.observation_features)
        if bad := [
            name for name, value in zip(ACTION_NAMES, target, strict=True) if not math.isfinite(value)
        ]:
            why = (
                f" (the object '{self.config.object_body}' is not tracked: a policy given its NaN "
                "position answers NaN)"
                if self._object_lost
                else ""
            )
            raise ValueError(f"{self}: action has non-finite values in {bad}; nothing moved{why}")
        return target

    # ----------------------------------------------------------------------------- faults
    def _check_hardware_errors(self) -> None:
        status = self._retried(lambda: self.bus.sync_read("Hardware_Error_Status", normalize=False))
        if faults := [self._describe(j, self._error_names(v)) for j, v in status.items() if v]:
            raise RuntimeError("; ".join(faults))

    @staticmethod
    def _error_names(status: int) -> str:
        return ", ".join(name for bit, name in HARDWARE_ERRORS.items() if status & bit) or f"0x{status:02x}"

    def _describe(self, joint: str, fault: str) -> str:
        motor = self.bus.motors[joint]
        return f"servo '{joint}' (id {motor.id}, {motor.model}): {fault}"

    def _faults(self) -> tuple[list[str], list[str]]:
        """The servos at fault, described, and the joints whose servo answers: a servo is at fault
        when it gives no valid answer to a ping, or when its Hardware_Error_Status has bits set (a
        Sync Read shows them; a servo with an error bit answers every Read and Write with an error)."""
        if not os.path.exists(self.config.port):
            return [f"the serial port {self.config.port} is gone (unplugged?)"], []
        answering, faults = self._answering()
        try:
            status = self._retried(
                lambda: self.bus.sync_read("Hardware_Error_Status", answering, normalize=False)
            )
        except Exception:
            return faults, answering
        return faults + [self._describe(j, self._error_names(v)) for j, v in status.items() if v], answering

    def _answering(self) -> tuple[list[str], list[str]]:
        """The joints whose servo answers a ping (with or without an error bit), and the others described."""
        answering, faults = [], []
        for joint in JOINTS:
            try:
                self._retried(lambda joint=joint: self.bus.ping(joint, raise_on_error=True))
            except RuntimeError:
                pass  # it answers, with an error bit
            except Exception as error:
                faults.append(self._describe(joint, f"no valid answer ({error})"))
                continue
            answering.append(joint)
        return answering, faults

    def _torque_off(self, answering: list[str]) -> list[str]:
        """Torque off on every servo that takes it; the joints whose servo may still be torqued: those
        not ``answering`` and those that read torque on after it (a servo shut down by its own error
        has its torque off already, though it answers the write with an error). Every servo is sent
        the torque-off (one that does not answer may still hear it), unless the port is gone."""
        if not os.path.exists(self.config.port):
            return list(JOINTS)
        self.bus.port_handler.is_using = False  # what a failed transaction left, as LeRobot's disconnect does
        for joint in JOINTS:
            with contextlib.suppress(Exception):
                self._retried(lambda joint=joint: self.bus.write("Torque_Enable", joint, 0))
        if not answering:
            return list(JOINTS)
        try:
            torque = self._retried(lambda: self.bus.sync_read("Torque_Enable", answering, normalize=False))
        except Exception:
            return list(JOINTS)
        return [j for j in JOINTS if torque.get(j, 1)]

    def _fail(self, doing: str, error: Exception) -> None:
        """Torque off (as far as the bus still answers), then raise naming the servos at fault."""
        with contextlib.suppress(Exception):
            self._drop_late_replies()
        faults, answering = self._faults()
        still_on = self._torque_off(answering)
        torque = f"torque may still be on for {still_on}" if still_on else "torque is off"
        at_fault = "; ".join(faults) or "no servo reports a fault"
        raise RuntimeError(f"{self}: {doing} failed ({error}); {at_fault}; {torque}") from error
