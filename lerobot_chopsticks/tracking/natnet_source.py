"""Rigid bodies from OptiTrack's NatNet stream, in the robot base frame, fresh or marked stale.

Built on the ``natnet`` client (PyPI ``natnet``, pure Python; the ``hardware`` extra). ``connect()``
asks the server for its version and its rigid-body descriptions (names -> ids), then the client's two
receiver threads take every frame of data; the frame callback only stores each body's raw sample
under a lock. ``latest(name)`` reads that sample and transforms it: a few microseconds, from any
thread (the robot calls it every control tick for the object).

A body is *stale* when it has never been tracked since connect(), when the newest frame that carried
it had ``tracking_valid`` false (Motive lost it), or when its last valid sample is older than
``stale_after_s`` (the body left the stream, or the stream stopped). A stale :class:`TrackedPose`
has no pose: reading its ``position`` or ``quaternion`` raises :class:`StalePoseError`, so a stale
sample cannot be used as a fresh one by mistake; ``stale``, ``age_s`` and ``reason`` say what is known.

Frames: Motive streams positions in metres in its own world frame (Y up by default) and quaternions
as (x, y, z, w); ``latest`` returns ``base_quaternion * q`` as (w, x, y, z), canonical (w >= 0), and
``R p + base_translation``. Calibrate the base transform once per set-up: put a rigid body on the
robot's tip (or touch a tracked pointer to it), move the arm to N >= 4 well-spread, non-collinear
tip positions, record the tracked position and the robot's own tip position (forward kinematics)
at each, and pass both lists to :func:`~lerobot_chopsticks.tracking.transforms.fit_base_transform`;
put its result in ``tracking.base_translation`` / ``tracking.base_quaternion``.

Keep Motive's stream small: at 240 Hz with marker data on, parsing the frames in Python costs a
CPU core a noticeable share; stream rigid bodies only (Streaming pane: markers off).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from lerobot_chopsticks.layout import canonicalize_quat

from .config_natnet import NatNetConfig, normalized_quat
from .transforms import quat_mul, quat_to_matrix

logger = logging.getLogger(__name__)

MIN_PROTOCOL = (3, 0)  # rigid bodies with tracking_valid and no per-body markers (NatNet 3.x, 4.x)
DESCRIPTION_REFRESH_S = 1.0  # an unknown name waits this long for fresh descriptions before failing


class StalePoseError(RuntimeError):
    """The pose of a stale rigid body was read; check ``TrackedPose.stale`` first."""


class UnknownRigidBodyError(KeyError):
    """A rigid-body name the NatNet server does not describe; the message lists those it does."""

    def __str__(self) -> str:  # KeyError's str() is the repr of its argument
        return str(self.args[0]) if self.args else ""


@dataclass(frozen=True)
class TrackedPose:
    """One rigid body as last tracked: its pose in the robot base frame unless ``stale``."""

    name: str
    stale: bool
    # Seconds since the last valid sample was received (math.inf: none since connect()).
    age_s: float
    # Why it is stale ("" when fresh).
    reason: str = ""
    frame_number: int | None = None  # the server's frame of the last valid sample
    _position: np.ndarray | None = field(default=None, repr=False)
    _quaternion: np.ndarray | None = field(default=None, repr=False)

    @property
    def position(self) -> np.ndarray:
        """(3,) m, robot base frame; raises :class:`StalePoseError` if stale."""
        if self.stale:
            raise StalePoseError(f"rigid body {self.name!r} is stale: {self.reason}")
        return self._position

    @property
    def quaternion(self) -> np.ndarray:
        """(4,) w, x, y, z (w >= 0), robot base frame; raises :class:`StalePoseError` if stale."""
        if self.stale:
            raise StalePoseError(f"rigid body {self.name!r} is stale: {self.reason}")
        return self._quaternion


def _natnet():
    try:
        import natnet
    except ImportError as e:
        raise ImportError(
            "NatNet tracking needs the 'natnet' package: pip install 'lerobot-chopsticks[hardware]'"
        ) from e
    return natnet


class NatNetRigidBodySource:
    """Named rigid bodies from a NatNet server; ``latest(name)`` is cheap and thread-safe."""

    def __init__(self, config: NatNetConfig):
        self.config = config
        self._R = quat_to_matrix(normalized_quat(config.base_quaternion, "tracking.base_quaternion"))
        self._t = np.asarray(config.base_translation, dtype=np.float64)
        self._q = normalized_quat(config.base_quaternion)
        self._client = None
        self._lock = threading.Lock()
        self._described = threading.Event()
        self._ids: dict[str, int] = {}  # name -> id, from the server's descriptions
        # id -> (monotonic time, frame number, tracking_valid, position, quaternion xyzw) of the newest
        # frame carrying the body, and of the newest one where it was valid.
        self._seen: dict[int, tuple] = {}
        self._valid: dict[int, tuple] = {}
        self._last_frame_t: float | None = None
        self.frames = 0  # frames of data received
        self.callback_errors = 0

    def __repr__(self) -> str:
        c = self.config
        return f"NatNetRigidBodySource({c.transmission} from {c.server_address}:{c.command_port})"

    @property
    def is_connected(self) -> bool:
        return self._client is not None

    @property
    def protocol_version(self) -> tuple[int, ...] | None:
        """The NatNet protocol version the server streams (e.g. (4, 1, 0, 0)), once connected."""
        return None if self._client is None else tuple(self._client.protocol_version.components)

    def connect(self) -> None:
        """Reach the server, read its rigid-body descriptions, start receiving frames.

        Raises ``ConnectionError`` (naming the address, the transmission type and what to check in
        Motive) if the server does not answer or sends no descriptions within ``connect_timeout_s``.
        """
        if self._client is not None:
            raise RuntimeError(f"{self} is already connected")
        natnet = _natnet()
        c = self.config
        client = natnet.NatNetClient(
            server_ip_address=c.server_address,
            local_ip_address=c.local_address,
            multicast_address=c.multicast_address,
            command_port=c.command_port,
            data_port=c.data_port,
            use_multicast=c.transmission == "multicast",
        )
        client.on_data_frame_received_event.handlers.append(self._on_frame)
        client.on_data_description_received_event.handlers.append(self._on_descriptions)
        where = (
            f"the NatNet server at {c.server_address}:{c.command_port} ({c.transmission}, local address "
            f"{c.local_address}"
            + (f", data on {c.multicast_address}:{c.data_port}" if c.transmission == "multicast" else "")
            + ")"
        )
        try:
            client.connect(timeout=c.connect_timeout_s)
        except TimeoutError:
            raise ConnectionError(
                f"no answer from {where} within {c.connect_timeout_s} s: is Motive running and streaming "
                f"(Streaming pane: Broadcast Frame Data on, Local Interface {c.server_address}, "
                f"Transmission Type {c.transmission})?"
            ) from None
        except natnet.NatNetError as e:
            raise ConnectionError(f"cannot open the sockets for {where}: {e}") from e
        except TypeError as e:  # natnet 0.3 parsing a frame of data before the server's info
            raise ConnectionError(
                f"{where} sent a frame of data before its reply to the connect request ({e}); connect again"
            ) from e
        version = tuple(client.protocol_version.components)
        if version[:2] < MIN_PROTOCOL:
            client.shutdown()
            raise ConnectionError(
                f"{where} streams NatNet {'.'.join(map(str, version))}; this source reads NatNet "
                f"{MIN_PROTOCOL[0]}.{MIN_PROTOCOL[1]} or later (Motive 2.0+; set Motive's bitstream version)"
            )
        self._client = client
        # The client's receiver threads are not daemons: started from a daemon thread they are, so
        # that a program that dies without disconnect() still exits.
        starter = threading.Thread(target=client.run_async, name="natnet-start", daemon=True)
        starter.start()
        starter.join()
        if not self._request_descriptions(c.connect_timeout_s):
            self.disconnect()
            raise ConnectionError(
                f"{where} answered but sent no rigid-body descriptions within {c.connect_timeout_s} s"
            )
        logger.info(
            f"{self}: NatNet {'.'.join(map(str, version))}, server "
            f"{client.server_info.application_name!r}, rigid bodies {self.names()}"
        )

    def disconnect(self) -> None:
        """Stop the receiver threads and close the sockets (waits up to about 0.2 s)."""
        client, self._client = self._client, None
        if client is not None:
            client.shutdown()
        with self._lock:
            self._seen.clear()
            self._valid.clear()
            self._last_frame_t = None

    def __enter__(self) -> NatNetRigidBodySource:
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()

    def names(self) -> list[str]:
        """The rigid-body names the server describes, sorted."""
        with self._lock:
            return sorted(self._ids)

    def latest(self, name: str) -> TrackedPose:
        """The rigid body ``name`` as last tracked, in the robot base frame (see :class:`TrackedPose`).

        Raises :class:`UnknownRigidBodyError` (listing the names the server describes) for a name the
        server does not describe, after asking it once more for its descriptions.
        """
        if self._client is None:
            raise RuntimeError(f"{self} is not connected")
        now = time.monotonic()
        with self._lock:
            body_id = self._ids.get(name)
            seen, valid = self._seen.get(body_id), self._valid.get(body_id)
            last_frame_t = self._last_frame_t
        if body_id is None:
            return self._unknown(name)
        if valid is None:
            reason = (
                "not tracked since connect() (tracking_valid false in every frame)"
                if seen is not None
                else self._absence(now, last_frame_t, "since connect()")
            )
            return TrackedPose(name, stale=True, age_s=math.inf, reason=reason)
        t, frame, _, position, rot = valid
        age = now - t
        if not seen[2]:
            return TrackedPose(
                name,
                stale=True,
                age_s=age,
                reason=f"tracking lost (tracking_valid false in frame {seen[1]}; last valid {age:.3f} s ago)",
                frame_number=frame,
            )
        if age > self.config.stale_after_s:
            reason = self._absence(
                now, last_frame_t, f"for {age:.3f} s (stale_after_s={self.config.stale_after_s})"
            )
            return TrackedPose(name, stale=True, age_s=age, reason=reason, frame_number=frame)
        qx, qy, qz, qw = rot
        quat = canonicalize_quat(quat_mul(self._q, np.array([qw, qx, qy, qz])))
        return TrackedPose(
            name,
            stale=False,
            age_s=age,
            frame_number=frame,
            _position=self._R @ np.asarray(position, dtype=np.float64) + self._t,
            _quaternion=quat,
        )

    def _absence(self, now: float, last_frame_t: float | None, how_long: str) -> str:
        if last_frame_t is None:
            return f"no frame of data from the server {how_long}"
        if now - last_frame_t > self.config.stale_after_s:
            return f"no frame of data from the server for {now - last_frame_t:.3f} s (stream stopped?)"
        return f"not in the server's frames {how_long}"

    def _unknown(self, name: str) -> TrackedPose:
        self._request_descriptions(DESCRIPTION_REFRESH_S)  # a body added in Motive after connect()
        with self._lock:
            known = name in self._ids
            names = sorted(self._ids)
        if known:
            return self.latest(name)
        raise UnknownRigidBodyError(
            f"no rigid body named {name!r} at the NatNet server {self.config.server_address}; "
            f"it describes {names if names else 'no rigid bodies'}"
        )

    def _request_descriptions(self, timeout: float) -> bool:
        self._described.clear()
        self._client.request_modeldef()
        return self._described.wait(timeout)

    # The callbacks run in the client's receiver threads: they must never raise (that would end the
    # thread, and with it the stream).
    def _on_descriptions(self, descriptions) -> None:
        try:
            ids = {d.name: d.id_num for d in descriptions.rigid_bodies if d.name is not None}
            with self._lock:
                self._ids = ids
            self._described.set()
        except Exception:
            self.callback_errors += 1
            logger.exception(f"{self}: bad rigid-body descriptions")

    def _on_frame(self, frame) -> None:
        try:
            now = time.monotonic()
            number = frame.prefix.frame_number
            with self._lock:
                self._last_frame_t = now
                self.frames += 1
                for body in frame.rigid_bodies:
                    sample = (now, number, bool(body.tracking_valid), body.pos, body.rot)
                    self._seen[body.id_num] = sample
                    if sample[2]:
                        self._valid[body.id_num] = sample
        except Exception:
            self.callback_errors += 1
            logger.exception(f"{self}: bad frame of data")
