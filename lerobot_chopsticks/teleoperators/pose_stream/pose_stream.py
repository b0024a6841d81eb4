"""Teleoperation by following absolute chopstick poses from an external tracker (paper Sec. III-A).

The tracker (or a script standing in for it) sends messages in the format of
:mod:`.protocol` to a loopback UDP socket, or they are read from a file, one line per control
step. ``get_action()`` returns the latest valid target pose; it waits for the first one (up to
``first_pose_timeout_s``) and never blocks afterwards. A malformed, stale or reordered message
is rejected: it is logged with where it came from and what is wrong (the first
``LOGGED_REJECTIONS`` one by one, then one summary per second), counted in ``rejected``, and the
last good target is kept, so it does not move the robot. A reset message makes the next action
carry the robot's ``scene.reset`` key. The work of one ``get_action()`` is bounded: of the
datagrams that arrived it decodes the newest ``MAX_MESSAGES`` and counts the older ones in
``dropped``, so a flood cannot stall the control loop.
"""

from __future__ import annotations

import logging
import socket
import time
from collections import deque
from pathlib import Path
from typing import IO

import numpy as np
from lerobot.lerobot_types import RobotAction
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_chopsticks.devices import PoseTargetTeleop
from lerobot_chopsticks.layout import ACTION_NAMES
from lerobot_chopsticks.robots.chopsticks.config_chopsticks import SCENE_RESET

from .config_pose_stream import PoseStreamTeleopConfig
from .protocol import MAX_MESSAGE_BYTES, StreamMessageError, parse_message

logger = logging.getLogger(__name__)

POLL_INTERVAL_S = 0.001
MAX_MESSAGES = 16  # datagrams decoded per get_action(), the newest; older ones are dropped unread
MAX_DRAIN = 1024  # datagrams taken from the socket per get_action(), however fast a sender floods it
SEQ_RESTART_GAP = 100  # a seq this far below the last accepted one is a restarted sender (1 s at 100 Hz)
LOGGED_REJECTIONS = 10  # rejections logged one by one; after them, one summary per REPORT_INTERVAL_S
REPORT_INTERVAL_S = 1.0


class UdpSource:
    """Non-blocking UDP socket; ``read()`` returns the newest datagrams that have arrived."""

    def __init__(self, host: str, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()  # the bound (host, port); port 0 picks a free one
        self._count = 0
        self.dropped = 0  # datagrams superseded by MAX_MESSAGES newer ones in the same read()
        self.exhausted = False  # a socket can always receive more

    def read(self) -> list[tuple[str, bytes]]:
        """The newest ``MAX_MESSAGES`` of the (at most ``MAX_DRAIN``) datagrams waiting."""
        newest: deque[tuple[int, object, bytes]] = deque(maxlen=MAX_MESSAGES)
        received = 0
        while received < MAX_DRAIN:
            try:
                data, sender = self.sock.recvfrom(MAX_MESSAGE_BYTES + 1)
            except BlockingIOError:
                break
            received += 1
            newest.append((self._count + received, sender, data))
        self._count += received
        self.dropped += received - len(newest)
        host, port = self.address
        return [(f"udp://{host}:{port} datagram {n} from {sender}", data) for n, sender, data in newest]

    def close(self) -> None:
        self.sock.close()


class FileSource:
    """A file of messages, one per line; ``read()`` returns the next non-blank line, if any."""

    def __init__(self, path: Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"pose-stream file {self.path} does not exist")
        self._file: IO[bytes] = self.path.open("rb")
        self._line = 0
        self.dropped = 0  # every line is decoded
        self.exhausted = False

    def read(self) -> list[tuple[str, bytes]]:
        while not self.exhausted:
            raw = self._file.readline()
            self._line += 1
            if not raw:
                self.exhausted = True
            elif raw.strip():
                return [(f"{self.path} line {self._line}", raw)]
        return []

    def close(self) -> None:
        self._file.close()


class PoseStreamTeleop(PoseTargetTeleop, Teleoperator):
    config_class = PoseStreamTeleopConfig
    name = "chopsticks_pose_stream"

    def __init__(self, config: PoseStreamTeleopConfig):
        super().__init__(config)
        self.config = config
        self.source: UdpSource | FileSource | None = None
        self.target: np.ndarray | None = None
        self.rejected = 0
        self.last_error: str | None = None
        self._reported = (0, 0)  # (rejected, dropped) already logged
        self._next_report = 0.0
        self._last_seq: int | None = None
        self._reset_pending = False

    @property
    def is_connected(self) -> bool:
        return self.source is not None

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        c = self.config
        self.source = UdpSource(c.host, c.port) if c.source == "udp" else FileSource(c.path)
        self.target, self._last_seq, self._reset_pending = None, None, False
        self._reported = (self.rejected, 0)  # a new source counts its drops from 0

    @check_if_not_connected
    def get_action(self) -> RobotAction:
        self._receive()
        if self.target is None:
            self._wait_for_first_pose()
        action: RobotAction = dict(zip(ACTION_NAMES, self.target.tolist(), strict=True))
        if self._reset_pending:
            self._reset_pending = False
            action[SCENE_RESET] = True
        return action

    @property
    def dropped(self) -> int:
        """Datagrams not decoded because more than ``MAX_MESSAGES`` arrived within one get_action()."""
        return self.source.dropped if self.source is not None else 0

    def _receive(self) -> None:
        for where, raw in self.source.read():
            try:
                message = parse_message(raw, self.config.quat_norm_tol)
                self._check_seq(message.seq, where)
            except StreamMessageError as e:
                self._reject(f"{where}: {e}")
                continue
            if message.seq is not None:
                self._last_seq = message.seq
            if message.reset:
                self._reset_pending = True
            else:
                self.target = message.pose
        self._report()

    def _check_seq(self, seq: int | None, where: str) -> None:
        """Reject a stale or reordered ``seq``; one far below the last starts a new stream."""
        if seq is None or self._last_seq is None or seq > self._last_seq:
            return
        if seq < self._last_seq - SEQ_RESTART_GAP:
            logger.warning(
                f"{where}: seq {seq} is more than {SEQ_RESTART_GAP} below the last accepted "
                f"{self._last_seq}; following it as a restarted sender"
            )
            return
        raise StreamMessageError(
            f"field 'seq' is {seq}, not above the last accepted {self._last_seq} (stale or reordered)"
        )

    def _reject(self, error: str) -> None:
        self.rejected += 1
        self.last_error = error
        if self.rejected <= LOGGED_REJECTIONS:
            logger.error(f"rejected pose-stream message ({error}); keeping the last target")
            self._reported = (self.rejected, self._reported[1])

    def _report(self) -> None:
        """Log the rejected and dropped messages not logged yet, at most once per REPORT_INTERVAL_S."""
        rejected, dropped = self.rejected - self._reported[0], self.dropped - self._reported[1]
        now = time.monotonic()
        if (rejected or dropped) and now >= self._next_report:
            logger.error(
                f"pose stream: {rejected} more message(s) rejected and {dropped} dropped unread (more "
                f"than {MAX_MESSAGES} per get_action()); last rejection: {self.last_error}"
            )
            self._reported = (self.rejected, self.dropped)
            self._next_report = now + REPORT_INTERVAL_S

    def _wait_for_first_pose(self) -> None:
        deadline = time.monotonic() + self.config.first_pose_timeout_s
        while self.target is None:
            if self.source.exhausted or time.monotonic() > deadline:
                where = self.config.path if self.config.source == "file" else self.source.address
                raise TimeoutError(
                    f"{self}: no valid pose from {self.config.source} source {where} "
                    f"({self.rejected} messages rejected; last error: {self.last_error})"
                )
            time.sleep(POLL_INTERVAL_S)
            self._receive()

    @check_if_not_connected
    def disconnect(self) -> None:
        self.source.close()
        self.source = None
