"""The 11-D state and 8-D action layout of the paper (Appendix A), in one place.

State  = [tip x, y, z (m), qw, qx, qy, qz, opening (rad), object x, y, z (m)]
Action = [tip x, y, z (m), qw, qx, qy, qz, opening (rad)]  (target end-effector pose)

Positions are the bottom (fixed) chopstick's tip and the object's centre in the robot
base frame; the quaternion is the orientation of the chopsticks frame (x along the bottom
stick towards its tip, z normal to the plane in which the sticks open), canonicalised to
qw >= 0; the opening is the hinge angle between the sticks (0 = tips together).
Datasets and the env also give the object position alone (``OBJECT``, ``OBJECT_NAMES``) as
``observation.environment_state``, the key LeRobot's ACT and Diffusion Policy read.
Every module that needs these indices or names imports them from here.

Also here, for the simulation, the robot and the teleoperators alike (no MuJoCo import at module
level): the control rate, the action's bounds (the workspace box and the opening range), the home
pose, the evaluation grid's seed-to-cell mapping, and the names as LeRobot device features.
"""

from __future__ import annotations

import numpy as np

# Names end in ".pos" as LeRobot's robot features do: lerobot-rollout hands a policy only the
# robot features named "*.pos" / "*.vel".
POSE_NAMES: tuple[str, ...] = (
    "tip_x.pos",
    "tip_y.pos",
    "tip_z.pos",
    "quat_w.pos",
    "quat_x.pos",
    "quat_y.pos",
    "quat_z.pos",
    "opening.pos",
)
OBJECT_NAMES: tuple[str, ...] = ("object_x.pos", "object_y.pos", "object_z.pos")
STATE_NAMES: tuple[str, ...] = POSE_NAMES + OBJECT_NAMES
ACTION_NAMES: tuple[str, ...] = POSE_NAMES

STATE_DIM = len(STATE_NAMES)  # 11
ACTION_DIM = len(ACTION_NAMES)  # 8

# Slices, valid for both the state and the action (the action is the state's pose part).
POS = slice(0, 3)
QUAT = slice(3, 7)
OPENING = 7
POSE = slice(0, 8)
OBJECT = slice(8, 11)

# Units of each dimension, for dataset cards and docs.
UNITS: dict[str, str] = {
    **{n: "m" for n in (*POSE_NAMES[POS], *OBJECT_NAMES)},
    **{n: "1 (unit quaternion, w first)" for n in POSE_NAMES[QUAT]},
    POSE_NAMES[OPENING]: "rad",
}


# The robot's joints, in the MJCF's order (sim/assets/chopsticks_robot.xml): the 6 arm joints and
# the chopsticks' opening hinge; a real arm's servos are named after them too.
ARM_JOINTS: tuple[str, ...] = (
    "base_yaw",
    "shoulder_pitch",
    "elbow_pitch",
    "wrist_pitch",
    "wrist_yaw",
    "wrist_roll",
)
OPENING_JOINT = "opening"

# The paper records and commands at 100 Hz (Appendix A): one action per 1 / FPS s.
FPS = 100
# Targets outside this box (tip position, m) are clamped into it.
WORKSPACE_LOW = np.array([0.25, -0.25, 0.0])
WORKSPACE_HIGH = np.array([0.70, 0.25, 0.35])
OPENING_RANGE = (0.0, 0.4)  # rad
HOME_POSE = np.array([0.42, 0.0, 0.12])  # tip position at home (m)
HOME_PITCH, HOME_ROLL = 0.7, 0.3  # rad: sticks pointing down-forward, opening plane tilted
HOME_OPENING = 0.12  # rad
# The paper's evaluation grid: GRID x GRID cells over the plate; seed s puts the object in cell
# s mod GRID**2 (grid_cell), so 25 consecutive seeds visit every cell once.
GRID = 5
CAMERA = "front"  # the scene camera of image observations -> "observation.images.front"


def orientation_quat(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll): the sticks' heading, downward pitch, roll."""
    import mujoco  # here, so that importing the layout stays cheap

    quat = np.empty(4)
    mujoco.mju_euler2Quat(quat, np.array([yaw, pitch, roll]), "zyx")
    return quat


def home_pose() -> np.ndarray:
    """The nominal home target pose (8,) of the simulation, where a teleoperator without feedback starts."""
    return np.array([*HOME_POSE, *orientation_quat(0.0, HOME_PITCH, HOME_ROLL), HOME_OPENING])


def grid_cell(seed: int) -> tuple[int, int]:
    """(row, col) of the grid cell of ``seed``: cell ``seed mod 25``, row-major, rows along x (away from the robot)."""
    return divmod(seed % (GRID * GRID), GRID)


def observation_hw_features(camera_shape: tuple[int, int, int] | None = None) -> dict[str, type | tuple]:
    """A robot's ``observation_features``: the 11 named state floats, plus the camera (H, W, 3) if any."""
    features: dict[str, type | tuple] = dict.fromkeys(STATE_NAMES, float)
    if camera_shape is not None:
        features[CAMERA] = tuple(camera_shape)
    return features


def action_hw_features() -> dict[str, type]:
    """A robot's ``action_features``: the 8 named target-pose floats."""
    return dict.fromkeys(ACTION_NAMES, float)


def canonicalize_quat(q: np.ndarray) -> np.ndarray:
    """Return unit quaternion(s) (w, x, y, z) with w >= 0: q and -q are the same rotation."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 1:
        # One quaternion (every env step): what the general case computes, without np.linalg.norm's
        # and np.where's overhead (norm along an axis is sqrt(add.reduce(q * q))).
        q = q / np.sqrt(np.add.reduce(q * q))
        return -q if q[0] < 0 else q
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def make_state(pose: np.ndarray, object_pos: np.ndarray) -> np.ndarray:
    """Concatenate an 8-D pose and an object position into the 11-D state, canonicalising the quaternion."""
    state = np.concatenate([np.asarray(pose, dtype=np.float64), np.asarray(object_pos, dtype=np.float64)])
    state[QUAT] = canonicalize_quat(state[QUAT])
    return state
