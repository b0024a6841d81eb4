"""Motion capture: named rigid bodies from OptiTrack's NatNet stream, in the robot base frame.

``NatNetRigidBodySource(NatNetConfig(...))`` with ``connect()`` / ``disconnect()`` and
``latest(name) -> TrackedPose`` (fresh pose, or stale with no pose; see :mod:`.natnet_source`). The
robot reads the object from it; the ``chopsticks_natnet`` teleoperator reads the operator's sticks.

Calibration, once per set-up: the tracker-to-robot-base transform (``NatNetConfig.base_translation``
/ ``base_quaternion``) with :func:`fit_base_transform` from points known in both frames, described
in :mod:`.natnet_source`. The package imports nothing itself: the device configs import
:mod:`.config_natnet` (numpy only); ``natnet`` and scipy come with :mod:`.natnet_source` and
:mod:`.transforms` when a device connects.
"""
