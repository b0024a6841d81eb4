"""A NatNet server stand-in (OptiTrack Motive's streaming side) on loopback UDP, for tests and the twin.

Implemented from the NatNet packet format (NatNet SDK 3.x/4.x; little-endian; every packet is
``uint16 message id, uint16 payload bytes, payload``), for the parts a rigid-body client uses:

* command port (``command_port``; 0 picks a free one): ``NAT_CONNECT`` -> ``NAT_SERVERINFO`` (the
  sSender_Server struct: application name[256], server version[4], NatNet version[4], clock
  frequency u64, data port u16, multicast flag u8, multicast group[4]); ``NAT_REQUEST_MODELDEF`` ->
  ``NAT_MODELDEF`` (rigid-body descriptions: name, id, parent id, offset, no markers);
  ``NAT_REQUEST_FRAMEOFDATA`` -> one frame; ``NAT_REQUEST`` (a command string) -> ``NAT_RESPONSE``
  (int32 0); ``NAT_KEEPALIVE`` -> nothing; ``NAT_DISCONNECT`` forgets the client; anything else ->
  ``NAT_UNRECOGNIZED_REQUEST``. Replies go to the request's sender.
* frames of data (``NAT_FRAMEOFDATA``) at ``rate_hz``: frame number, empty marker sets and unlabeled
  markers, the rigid bodies (id, position, quaternion x y z w, mean marker error, params with bit 0
  = tracking_valid), empty skeletons, assets (4.1+), labeled markers, force plates and devices,
  and the suffix (timecode, timestamp f64, three u64 high-resolution stamps, the 4.x precision
  timestamp, params). From 4.1 each list is preceded by its size in bytes as well as its count.
  Multicast: sent to ``multicast_address:data_port`` on the loopback interface. Unicast: sent to
  every client that connected (to the address it sent from, as Motive does) and was heard from in
  the last ``CLIENT_TIMEOUT_S`` (the client's keep-alives).

An untracked body is sent with tracking_valid 0 and a zero pose (as a client that ignores the flag
would be fooled by). ``set_pose``, ``set_tracked``, ``stop_sending`` / ``resume_sending`` drive it.
"""

from __future__ import annotations

import contextlib
import socket
import struct
import threading
import time
from dataclasses import dataclass

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_UNRECOGNIZED_REQUEST = 100

DATASET_RIGID_BODY = 1
VERSIONS = ((3, 0), (3, 1), (4, 0), (4, 1))
CLIENT_TIMEOUT_S = 3.0


@dataclass
class _Body:
    id: int
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    tracked: bool = False  # no pose until set_pose()


def _packet(message_id: int, payload: bytes) -> bytes:
    return struct.pack("<HH", message_id, len(payload)) + payload


def _free_udp_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class NatNetServer:
    """``with NatNetServer(["cube", "stick"], version=(4, 1)) as server: server.set_pose("cube", ...)``"""

    def __init__(
        self,
        bodies: list[str] | dict[str, int],
        version: tuple[int, int] = (4, 1),
        rate_hz: float = 100.0,
        transmission: str = "unicast",
        host: str = "127.0.0.1",
        command_port: int = 0,
        multicast_address: str = "239.255.42.99",
        data_port: int = 1511,
        application_name: str = "NatNetServer twin",
    ):
        if tuple(version[:2]) not in VERSIONS:
            raise ValueError(f"version must be one of {VERSIONS}, got {version}")
        if transmission not in ("unicast", "multicast"):
            raise ValueError(f"transmission must be 'unicast' or 'multicast', got {transmission!r}")
        ids = bodies if isinstance(bodies, dict) else {name: i + 1 for i, name in enumerate(bodies)}
        self.version = (*version[:2], 0, 0)
        self.rate_hz = rate_hz
        self.transmission = transmission
        self.host = host
        self.multicast_address = multicast_address
        self.data_port = data_port
        self.application_name = application_name
        self._bodies = {name: _Body(body_id) for name, body_id in ids.items()}
        self._lock = threading.Lock()
        self._clients: dict[tuple[str, int], float] = {}  # unicast client address -> last heard
        self._sending = threading.Event()
        self._sending.set()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.frame_number = 0
        self.frames_sent = 0
        self.requests: list[int] = []  # message ids received on the command port, in order
        self._command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._command.bind((host, command_port))
        self._command.settimeout(0.05)
        self.command_port = self._command.getsockname()[1]
        self._data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if transmission == "multicast":
            self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(host))
            self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)

    # --- driving it -----------------------------------------------------------------------------
    def set_pose(self, name: str, position, quaternion=(1.0, 0.0, 0.0, 0.0), tracked: bool = True) -> None:
        """Body ``name`` at ``position`` (m) and ``quaternion`` (w, x, y, z), in the tracker's frame."""
        w, x, y, z = (float(v) for v in quaternion)
        with self._lock:
            body = self._bodies[name]
            body.position = tuple(float(v) for v in position)
            body.quat_xyzw = (x, y, z, w)
            body.tracked = tracked

    def set_tracked(self, name: str, tracked: bool) -> None:
        """Mark body ``name`` tracked (its last pose) or untracked (tracking_valid 0, zero pose)."""
        with self._lock:
            self._bodies[name].tracked = tracked

    def stop_sending(self) -> None:
        """No more frames of data (the command port still answers) until ``resume_sending()``."""
        self._sending.clear()

    def resume_sending(self) -> None:
        self._sending.set()

    @property
    def clients(self) -> list[tuple[str, int]]:
        with self._lock:
            return list(self._clients)

    # --- life cycle -------------------------------------------------------------------------------
    def start(self) -> NatNetServer:
        self._threads = [
            threading.Thread(target=self._serve_commands, name="natnet-twin-command", daemon=True),
            threading.Thread(target=self._send_frames, name="natnet-twin-data", daemon=True),
        ]
        for thread in self._threads:
            thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._command.close()
        self._data.close()

    def __enter__(self) -> NatNetServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # --- the wire ---------------------------------------------------------------------------------
    def _at_least(self, major: int, minor: int = 0) -> bool:
        return self.version[:2] >= (major, minor)

    def server_info(self) -> bytes:
        name = self.application_name.encode("utf-8")[:255].ljust(256, b"\0")
        payload = name + bytes((3, 1, 0, 0)) + bytes(self.version)
        payload += struct.pack("<QHB", 1_000_000_000, self.data_port, self.transmission == "multicast")
        payload += socket.inet_aton(self.multicast_address)
        return _packet(NAT_SERVERINFO, payload)

    def model_definitions(self) -> bytes:
        with self._lock:
            bodies = [(name, body.id) for name, body in self._bodies.items()]
        payload = struct.pack("<I", len(bodies))
        for name, body_id in bodies:
            dataset = name.encode("utf-8") + b"\0" + struct.pack("<ii3f", body_id, -1, 0.0, 0.0, 0.0)
            if self._at_least(3):
                dataset += struct.pack("<I", 0)  # markers: count, then positions, labels (4.0+: names)
            payload += struct.pack("<I", DATASET_RIGID_BODY)
            if self._at_least(4, 1):
                payload += struct.pack("<I", len(dataset))
            payload += dataset
        return _packet(NAT_MODELDEF, payload)

    def _list(self, items: list[bytes]) -> bytes:
        data = b"".join(items)
        head = struct.pack("<I", len(items))
        return head + (struct.pack("<I", len(data)) if self._at_least(4, 1) else b"") + data

    def frame_of_data(self) -> bytes:
        with self._lock:
            self.frame_number += 1
            number = self.frame_number
            rigid_bodies = []
            for body in self._bodies.values():
                position = body.position if body.tracked else (0.0, 0.0, 0.0)
                quat = body.quat_xyzw if body.tracked else (0.0, 0.0, 0.0, 0.0)
                rigid_bodies.append(
                    struct.pack("<I3f4ffh", body.id, *position, *quat, 0.0002, 0x01 if body.tracked else 0)
                )
        payload = struct.pack("<I", number)
        payload += self._list([])  # marker sets
        payload += self._list([])  # legacy unlabeled markers
        payload += self._list(rigid_bodies)
        payload += self._list([])  # skeletons
        if self._at_least(4, 1):
            payload += self._list([])  # assets
        payload += self._list([])  # labeled markers
        payload += self._list([])  # force plates
        payload += self._list([])  # devices
        stamp = time.monotonic_ns()
        payload += struct.pack("<IId", 0, 0, number / self.rate_hz)
        payload += struct.pack("<QQQ", stamp, stamp, stamp)  # 3.0+: high-resolution stamps
        if self._at_least(4):
            payload += struct.pack("<II", int(time.time()), 0)  # 4.x: precision timestamp
        payload += struct.pack("<h", 0)
        return _packet(NAT_FRAMEOFDATA, payload)

    def _serve_commands(self) -> None:
        while not self._stop.is_set():
            try:
                data, sender = self._command.recvfrom(65536)
            except (TimeoutError, BlockingIOError):
                continue
            except OSError:  # an ICMP "port unreachable" of a client gone, or the socket closed
                if self._stop.is_set():
                    return
                continue
            if len(data) < 4:
                continue
            message_id = struct.unpack_from("<H", data)[0]
            self.requests.append(message_id)
            reply = {
                NAT_CONNECT: self.server_info,
                NAT_REQUEST_MODELDEF: self.model_definitions,
                NAT_REQUEST_FRAMEOFDATA: self.frame_of_data,
                NAT_REQUEST: lambda: _packet(NAT_RESPONSE, struct.pack("<i", 0)),
            }.get(message_id)
            if reply is None and message_id not in (NAT_KEEPALIVE, NAT_DISCONNECT):
                reply = lambda: _packet(NAT_UNRECOGNIZED_REQUEST, b"")  # noqa: E731
            if reply is not None:
                self._send(self._command, reply(), sender)
            # A client gets frames once it has the reply to its connect, as from Motive (natnet 0.3
            # fails to parse a frame that comes before the server's info).
            with self._lock:
                if message_id == NAT_DISCONNECT:
                    self._clients.pop(sender, None)
                elif message_id == NAT_CONNECT or sender in self._clients:
                    self._clients[sender] = time.monotonic()

    def _send_frames(self) -> None:
        period = 1.0 / self.rate_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.monotonic()  # fell behind: no burst to catch up
            if not self._sending.is_set():
                continue
            packet = self.frame_of_data()
            if self.transmission == "multicast":
                self._send(self._data, packet, (self.multicast_address, self.data_port))
            else:
                now = time.monotonic()
                with self._lock:
                    for address, heard in list(self._clients.items()):
                        if now - heard > CLIENT_TIMEOUT_S:
                            del self._clients[address]
                    clients = list(self._clients)
                for address in clients:
                    self._send(self._command, packet, address)
            self.frames_sent += 1

    def _send(self, sock: socket.socket, packet: bytes, address) -> None:
        with contextlib.suppress(OSError):  # a client gone: what a UDP server sees of it
            sock.sendto(packet, address)
