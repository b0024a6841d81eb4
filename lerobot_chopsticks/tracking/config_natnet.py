"""Configuration of the NatNet (OptiTrack Motive) rigid-body source; cheap to import (no ``natnet``).

Nested in a device config (``--teleop.tracking.*``, ``--robot.tracking.*``); the defaults are
Motive's (NatNet command port 1510, data port 1511, multicast group 239.255.42.99).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TRANSMISSIONS = ("multicast", "unicast")


def normalized_quat(q, what: str = "quaternion", tol: float = 1e-3) -> np.ndarray:
    """``q`` (w, x, y, z) as a unit float array; a norm farther than ``tol`` from 1 is an error."""
    q = np.asarray(q, dtype=np.float64).reshape(-1)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(f"{what} must be 4 finite numbers (w, x, y, z), got {q.tolist()}")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > tol:
        raise ValueError(f"{what} (w, x, y, z) must be a unit quaternion, got {q.tolist()} (norm {norm:.6g})")
    return q / norm


@dataclass
class NatNetConfig:
    # The machine running Motive, as set in Motive's Streaming pane ("Local Interface").
    server_address: str = "127.0.0.1"
    # This machine's address on the network to Motive (the interface that joins the multicast group).
    local_address: str = "127.0.0.1"
    # Motive's "Transmission Type": "multicast" (Motive's default) or "unicast".
    transmission: str = "multicast"
    multicast_address: str = "239.255.42.99"
    command_port: int = 1510
    data_port: int = 1511
    # Tracker-to-robot-base transform: a point p in Motive's frame is R p + t in the robot base frame,
    # R the rotation of base_quaternion (w, x, y, z), t = base_translation (m). Measure it once per
    # set-up (see lerobot_chopsticks.tracking: tracking.fit_base_transform); the identity default is
    # only right if Motive's ground plane was set on the robot base, z up.
    base_translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    base_quaternion: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    # A rigid body whose last valid sample is older than this (s) is stale.
    stale_after_s: float = 0.1
    # How long connect() waits for the server's answer and for its rigid-body descriptions (s).
    connect_timeout_s: float = 5.0

    def __post_init__(self):
        if self.transmission not in TRANSMISSIONS:
            raise ValueError(
                f"tracking.transmission must be one of {list(TRANSMISSIONS)}, got {self.transmission!r}"
            )
        for name in ("command_port", "data_port"):
            port = getattr(self, name)
            if not 0 < port < 65536:
                raise ValueError(f"tracking.{name} must be a port number 1..65535, got {port}")
        if len(self.base_translation) != 3:
            raise ValueError(f"tracking.base_translation must be 3 numbers (m), got {self.base_translation}")
        normalized_quat(self.base_quaternion, "tracking.base_quaternion")
        if not self.stale_after_s > 0:
            raise ValueError(f"tracking.stale_after_s must be > 0, got {self.stale_after_s}")
        if not self.connect_timeout_s > 0:
            raise ValueError(f"tracking.connect_timeout_s must be > 0, got {self.connect_timeout_s}")
