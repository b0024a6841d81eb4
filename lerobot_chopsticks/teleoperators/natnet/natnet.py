"""Teleoperation with motion-captured chopsticks (paper Sec. III-A): the operator holds a pair of
chopsticks tracked by OptiTrack, and the robot's chopsticks follow them.

Two rigid bodies, one per stick (``body``: the bottom stick, fixed in the hand; ``top_body``: the
top stick, moved by the fingers), read through :class:`~lerobot_chopsticks.tracking.NatNetRigidBodySource`.
The action is the robot's 8-D target pose (``layout.ACTION_NAMES``):

* tip position and orientation: the bottom stick's pose through the rigid-body-to-tip calibration
  (``tip_translation``, ``tip_quaternion``: the tip frame in the body's frame), in the robot base
  frame (the source applies ``tracking.base_*``);
* opening: the angle between the two sticks' axes (the tip frame's x, and ``top_axis`` of the top
  body) minus ``closed_angle_rad``, clipped to ``layout.OPENING_RANGE``. Why two bodies: the
  opening is the hinge angle between the sticks, which is what two tracked sticks give directly,
  with no model of the hand; one marker cluster per stick is also what Motive tracks robustly
  (markers on a single body cannot tell the top stick's motion from a deformation).

Calibration, once per pair of sticks (the body frames are whatever Motive chose when the rigid
bodies were created; keep them, or the calibration no longer applies):

1. Tip position: put the bottom stick's tip in a small dimple and rock the stick about it in every
   direction while recording ``source.latest(body)`` (any fixed base transform will do);
   ``tracking.pivot_calibration(positions, quaternions)`` gives the tip in the body frame and a
   residual (a few mm at most) -> ``tip_translation``.
2. Tip orientation: the tip frame's x runs along the bottom stick towards its tip, its z is normal to
   the plane in which the sticks open. Pivot-calibrate the bottom stick's back end too (or any
   second point on its axis): x = tip - back end, in the body frame. Hold the sticks open, and take
   z = x cross (the top stick's direction, in the bottom body's frame).
   ``tracking.frame_quaternion(x, z)`` -> ``tip_quaternion``.
3. Top axis: pivot-calibrate the top stick's tip and back end the same way in its own body frame;
   ``top_axis`` = tip - back end.
4. Closed angle: hold the tips together; ``stick_angle_rad`` of the teleoperator (the last angle
   between the axes, logged at connect) -> ``closed_angle_rad``.

Lost tracking (either body stale: ``tracking_valid`` false or unseen for ``tracking.stale_after_s``):
``get_action()`` holds the last target and logs one warning naming the body and why, and one line
when tracking is back. Before the first tracked pose it waits up to ``first_pose_timeout_s``, then
raises ``TimeoutError``. An unknown body name fails ``connect()``, listing the server's names.
"""

from __future__ import annotations

import logging
import time

import numpy as np
from lerobot.lerobot_types import RobotAction
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_chopsticks.devices import PoseTargetTeleop
from lerobot_chopsticks.layout import ACTION_NAMES, OPENING_RANGE
from lerobot_chopsticks.tracking.config_natnet import normalized_quat
from lerobot_chopsticks.tracking.natnet_source import NatNetRigidBodySource, TrackedPose
from lerobot_chopsticks.tracking.transforms import compose, quat_to_matrix

from .config_natnet import NatNetTeleopConfig

logger = logging.getLogger(__name__)

POLL_INTERVAL_S = 0.001


class NatNetTeleop(PoseTargetTeleop, Teleoperator):
    config_class = NatNetTeleopConfig
    name = "chopsticks_natnet"

    def __init__(self, config: NatNetTeleopConfig):
        super().__init__(config)
        self.config = config
        self.source: NatNetRigidBodySource | None = None
        self.target: np.ndarray | None = None  # the last target pose (8,)
        self.stick_angle_rad: float | None = None  # the last angle between the sticks' axes
        self.lost_since: float | None = None  # monotonic time tracking was lost, while it is
        self.losses = 0  # tracking losses since connect()
        self._tip_position = np.asarray(config.tip_translation, dtype=np.float64)
        self._tip_quat = normalized_quat(config.tip_quaternion)
        axis = np.asarray(config.top_axis, dtype=np.float64)
        self._top_axis = axis / np.linalg.norm(axis)

    @property
    def is_connected(self) -> bool:
        return self.source is not None

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        source = NatNetRigidBodySource(self.config.tracking)
        source.connect()
        try:
            for name in (self.config.body, self.config.top_body):
                source.latest(name)  # an unknown name raises here, not in the control loop
        except BaseException:
            source.disconnect()
            raise
        self.source = source
        self.target, self.stick_angle_rad, self.lost_since, self.losses = None, None, None, 0

    @check_if_not_connected
    def get_action(self) -> RobotAction:
        self._track()
        if self.target is None:
            self._wait_for_first_pose()
        return dict(zip(ACTION_NAMES, self.target.tolist(), strict=True))

    def _bodies(self) -> tuple[TrackedPose, TrackedPose]:
        return self.source.latest(self.config.body), self.source.latest(self.config.top_body)

    def _track(self) -> tuple[TrackedPose, TrackedPose]:
        bottom, top = bodies = self._bodies()
        if bottom.stale or top.stale:
            if self.target is not None and self.lost_since is None:
                self.lost_since = time.monotonic()
                self.losses += 1
                stale = "; ".join(f"{b.name!r}: {b.reason}" for b in bodies if b.stale)
                logger.warning(f"{self}: tracking lost ({stale}); holding the last target pose")
            return bodies
        position, quat = compose(bottom.position, bottom.quaternion, self._tip_position, self._tip_quat)
        bottom_axis = quat_to_matrix(quat)[:, 0]
        top_axis = quat_to_matrix(top.quaternion) @ self._top_axis
        first = self.stick_angle_rad is None
        self.stick_angle_rad = float(np.arccos(np.clip(bottom_axis @ top_axis, -1.0, 1.0)))
        if first:
            logger.info(f"{self}: tracking both sticks; angle between them {self.stick_angle_rad:.4f} rad")
        opening = float(np.clip(self.stick_angle_rad - self.config.closed_angle_rad, *OPENING_RANGE))
        self.target = np.concatenate([position, quat, [opening]])
        if self.lost_since is not None:
            logger.warning(f"{self}: tracking back after {time.monotonic() - self.lost_since:.2f} s")
            self.lost_since = None
        return bodies

    def _wait_for_first_pose(self) -> None:
        deadline = time.monotonic() + self.config.first_pose_timeout_s
        while True:
            bodies = self._track()
            if self.target is not None:
                return
            if time.monotonic() > deadline:
                break
            time.sleep(POLL_INTERVAL_S)
        stale = "; ".join(f"{b.name!r}: {b.reason}" for b in bodies if b.stale)
        raise TimeoutError(
            f"{self}: no tracked pose of both sticks from {self.source} within "
            f"{self.config.first_pose_timeout_s} s ({stale})"
        )

    @check_if_not_connected
    def disconnect(self) -> None:
        self.source.disconnect()
        self.source = None
