"""Rigid transforms for tracking (scipy's ``Rotation``), and the calibrations they need.

Quaternions are (w, x, y, z), unit length, as in :mod:`lerobot_chopsticks.layout`. A pose is a
position (3,) and a quaternion (4,); ``compose(a, b)`` is the pose ``a * b`` (``b`` expressed in
``a``'s frame, brought into the frame ``a`` is expressed in).

Calibrations (docs in :mod:`lerobot_chopsticks.tracking` and the teleoperator's docstring):

* :func:`fit_base_transform`: the tracker-to-robot-base transform from points known in both frames;
* :func:`pivot_calibration`: a tool tip's offset in its rigid body's frame, from poses of the body
  pivoting about the tip;
* :func:`frame_quaternion`: the orientation of a frame given two of its axes (the tip frame: x along
  the stick, z normal to the plane the sticks open in).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from lerobot_chopsticks.layout import canonicalize_quat


def _rotation(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.asarray(q, dtype=np.float64), scalar_first=True)


def _quat(rotation: Rotation) -> np.ndarray:
    """(w, x, y, z) with w >= 0."""
    return canonicalize_quat(rotation.as_quat(scalar_first=True))


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of the unit quaternion ``q`` (w, x, y, z)."""
    return _rotation(q).as_matrix()


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of the rotation matrix ``R``."""
    return _quat(Rotation.from_matrix(R))


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of quaternions (w, x, y, z): rotate by ``b``, then by ``a`` (w >= 0)."""
    return _quat(_rotation(a) * _rotation(b))


def compose(
    position_a: np.ndarray, quat_a: np.ndarray, position_b: np.ndarray, quat_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The pose ``a * b``: position ``p_a + R_a p_b``, orientation ``q_a q_b`` (canonical, w >= 0)."""
    rotation_a = _rotation(quat_a)
    return position_a + rotation_a.apply(position_b), _quat(rotation_a * _rotation(quat_b))


def fit_base_transform(tracker_points, base_points) -> tuple[np.ndarray, np.ndarray]:
    """Tracker-to-robot-base transform ``(translation, quaternion)`` from N >= 3 matched points.

    ``tracker_points`` (N, 3): points as the tracker reports them (e.g. a rigid body on the robot's
    tip, at N poses of the arm); ``base_points`` (N, 3): the same points in the robot base frame (the
    robot's forward kinematics). Returns the least-squares rigid transform (Kabsch) with
    ``base = R tracker + translation``, ``R`` the rotation of ``quaternion`` (w, x, y, z). The points
    must not be collinear.
    """
    P = np.asarray(tracker_points, dtype=np.float64)
    Q = np.asarray(base_points, dtype=np.float64)
    if P.shape != Q.shape or P.ndim != 2 or P.shape[1] != 3 or len(P) < 3:
        raise ValueError(f"need two matching (N >= 3, 3) point arrays, got {P.shape} and {Q.shape}")
    p0, q0 = P.mean(axis=0), Q.mean(axis=0)
    spread = np.linalg.svd(P - p0, compute_uv=False)
    if spread[1] < 1e-9 * max(spread[0], 1e-12):
        raise ValueError("the points are (nearly) collinear: the rotation is not determined")
    rotation, _ = Rotation.align_vectors(Q - q0, P - p0)  # Kabsch: Q - q0 ~ R (P - p0)
    return q0 - rotation.apply(p0), _quat(rotation)


def pivot_calibration(positions, quaternions) -> tuple[np.ndarray, float]:
    """A tool tip's position in its rigid body's frame, from N >= 3 poses of the body pivoting about it.

    Hold the tip in a small dimple and rock the tool about it in every direction while recording the
    body's poses (``positions`` (N, 3), ``quaternions`` (N, 4) w, x, y, z; any one frame). The tip
    ``t`` in the body frame and the pivot ``d`` satisfy ``R_i t + p_i = d`` for every pose; returns
    ``(t, rms residual in m)`` of the least-squares solution. A residual above a millimetre or two
    means the tip slipped or the body was poorly tracked.
    """
    p = np.asarray(positions, dtype=np.float64)
    qs = np.asarray(quaternions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or qs.shape != (len(p), 4) or len(p) < 3:
        raise ValueError(f"need (N >= 3, 3) positions and (N, 4) quaternions, got {p.shape} and {qs.shape}")
    A = np.concatenate([np.hstack([matrix, -np.eye(3)]) for matrix in _rotation(qs).as_matrix()])
    b = -p.reshape(-1)
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    residual = float(np.sqrt(np.mean((A @ x - b) ** 2)))
    return x[:3], residual


def frame_quaternion(x_axis, z_axis) -> np.ndarray:
    """Quaternion (w, x, y, z) of the frame with x along ``x_axis`` and z as near ``z_axis`` as is
    orthogonal to it (both given in the parent frame; y completes a right-handed frame)."""
    x = np.asarray(x_axis, dtype=np.float64)
    z = np.asarray(z_axis, dtype=np.float64)
    x = x / np.linalg.norm(x)
    z = z - (z @ x) * x
    if np.linalg.norm(z) < 1e-9:
        raise ValueError("z_axis is parallel to x_axis")
    z /= np.linalg.norm(z)
    return matrix_to_quat(np.column_stack([x, np.cross(z, x), z]))
