"""Pose-stream teleoperator config (``--teleop.type=chopsticks_pose_stream``); cheap to import."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lerobot.teleoperators.config import TeleoperatorConfig

from .protocol import DEFAULT_QUAT_NORM_TOL

SOURCES = ("udp", "file")


@TeleoperatorConfig.register_subclass("chopsticks_pose_stream")
@dataclass(kw_only=True)
class PoseStreamTeleopConfig(TeleoperatorConfig):
    # "udp": datagrams arriving at host:port; "file": the lines of `path`, one per get_action().
    source: str = "udp"
    host: str = "127.0.0.1"
    port: int = 5005
    path: Path | None = None
    # How long the first get_action() waits for the first valid pose before giving up.
    first_pose_timeout_s: float = 10.0
    quat_norm_tol: float = DEFAULT_QUAT_NORM_TOL

    def __post_init__(self):
        if self.source not in SOURCES:
            raise ValueError(f"teleop.source must be one of {list(SOURCES)}, got {self.source!r}")
        if self.source == "file" and self.path is None:
            raise ValueError("teleop.source=file needs --teleop.path=<file of JSON lines>")
