"""Motion capture: named rigid bodies from OptiTrack's NatNet stream, in the robot base frame.

``NatNetRigidBodySource(NatNetConfig(...))`` with ``connect()`` / ``disconnect()`` and
``latest(name) -> TrackedPose`` (fresh pose, or stale with no pose; see :mod:`.natnet_source`). The
robot reads the object from it; the ``chopsticks_natnet`` teleoperator reads the operator's sticks.

Calibration, once per set-up: the tracker-to-robot-base transform (``NatNetConfig.base_translation``
/ ``base_quaternion``) with :func:`fit_base_transform` from points known in both frames, described
in :mod:`.natnet_source`. Importing this package does not import ``natnet`` (``connect()`` does).
"""

from .config_natnet import TRANSMISSIONS, NatNetConfig
from .natnet_source import NatNetRigidBodySource, StalePoseError, TrackedPose, UnknownRigidBodyError
from .transforms import fit_base_transform, frame_quaternion, pivot_calibration

__all__ = [
    "TRANSMISSIONS",
    "NatNetConfig",
    "NatNetRigidBodySource",
    "StalePoseError",
    "TrackedPose",
    "UnknownRigidBodyError",
    "fit_base_transform",
    "frame_quaternion",
    "pivot_calibration",
]
