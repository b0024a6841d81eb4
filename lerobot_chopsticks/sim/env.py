"""Gymnasium env of the chopstick robot picking up a cube or a ball from a plate (paper Sec. III).

Control (paper Appendix A): an 8-D target end-effector pose at 100 Hz goes through
damped-least-squares IK (Pinocchio, warm-started at the measured joints) to joint targets,
tracked by the joint PD loop at 500 Hz (2 ms physics step, 5 substeps per action).
The observation is the 11-D state of :mod:`lerobot_chopsticks.layout`, computed with the
(possibly erroneous, see :mod:`~lerobot_chopsticks.sim.kinematics`) model from the measured
joints, plus the tracked object position.

Success (paper Sec. III-B): the object touches both sticks, its centre is at least
``LIFT_HEIGHT`` above its resting height, and both hold for ``HOLD_TIME`` without a break.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from lerobot_chopsticks import layout
from lerobot_chopsticks.env_settings import DEFAULTS
from lerobot_chopsticks.layout import (
    ARM_JOINTS,
    FPS,
    OPENING_JOINT,
    OPENING_RANGE,
    WORKSPACE_HIGH,
    WORKSPACE_LOW,
    orientation_quat,  # noqa: F401  (tests and benchmarks import it from here)
)
from lerobot_chopsticks.sim.kinematics import Kinematics
from lerobot_chopsticks.sim.scene import (
    BOTTOM_STICK_GEOMS,
    TOP_STICK_GEOMS,
    build_model,
    control_substeps,
    object_spec,
    plate_from_model,
)

LIFT_HEIGHT = 0.03  # m above the resting height
HOLD_TIME = 1.0  # s
PLACEMENT_MARGIN = 0.02  # m between a random placement and the plate's edge
HOME_JITTER = 0.02  # rad, std of the seeded perturbation of the home joints
_INSTABILITY_WARNINGS = [
    int(w)
    for w in (
        mujoco.mjtWarning.mjWARN_BADQPOS,
        mujoco.mjtWarning.mjWARN_BADQVEL,
        mujoco.mjtWarning.mjWARN_BADQACC,
    )
]


class ChopsticksEnv(gym.Env):
    """Pick up ``task`` ("cube", "ball20", "ball14") and hold it in the air for 1 s.

    ## Description
    A 6-DOF arm holds a pair of chopsticks with one actuated hinge (Ke et al., ICRA 2021). The
    object lies on a plate in front of the robot; the policy commands the chopsticks' target pose
    at 100 Hz, the env turns it into joint targets with IK by its believed model (``model_error``)
    and runs MuJoCo's position servos at 500 Hz (5 physics steps per action).

    ## Action space
    ``Box(8,)`` float32 (``layout.ACTION_NAMES``): the target tip position x, y, z (m, robot base
    frame, clamped to the workspace box ``layout.WORKSPACE_LOW`` .. ``WORKSPACE_HIGH``), the
    orientation quaternion qw, qx, qy, qz (normalised by the IK; a zero norm is an error) and the
    opening (rad, clamped to ``layout.OPENING_RANGE``). A wrong shape or a non-finite value raises.

    ## Observation space
    ``Dict``: ``agent_pos`` ``Box(11,)`` float64 (``layout.STATE_NAMES``): tip position, quaternion
    (qw >= 0), opening, object position, the tip pose by the believed model; ``environment_state``
    ``Box(3,)``: the object position alone (LeRobot's ``observation.environment_state``); with
    ``obs_type="pixels_state"`` also ``pixels[camera]``, an RGB ``(height, width, 3)`` uint8 image.

    ## Reward and termination
    Reward 1.0 on the step that completes the task, else 0.0 (sparse). The task is complete when
    the object has been lifted ``LIFT_HEIGHT`` (3 cm) above its resting height while touching both
    sticks for ``HOLD_TIME`` (1 s) without a break. ``terminated`` on success or on a physics
    instability (the state is reset; ``info["physics_error"]``); ``truncated`` after
    ``episode_length`` steps. ``info``: ``is_success``, ``object_xy``, ``seed``,
    ``model_error_seed``, ``held_time`` (s), and after a step ``clamped``, ``ik_residual``.

    ## Starting state
    ``reset(seed=s)`` depends on ``s`` alone: the object on the plate (``placement="grid"``: the
    5 x 5 evaluation cell of ``s``, ``layout.grid_cell``; ``"random"``: uniform, 2 cm from the
    edge; ``options={"object_xy": ...}`` overrides it), the arm at the MJCF's ``home`` keyframe with
    joint jitter of ``HOME_JITTER`` rad.

    ## Version history
    - ``lerobot_chopsticks/ChopsticksPick-v0`` (LeRobot env type ``chopsticks``): the first and
      only version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": FPS}

    def __init__(
        self,
        task: str = DEFAULTS.task,
        placement: str = DEFAULTS.placement,
        model_error: float = DEFAULTS.model_error,
        model_error_seed: int = DEFAULTS.model_error_seed,
        actuation_noise: float = DEFAULTS.actuation_noise,
        episode_length: int = DEFAULTS.episode_length,
        obs_type: str = DEFAULTS.obs_type,
        render_mode: str | None = None,
        camera: str = DEFAULTS.camera,
        width: int = DEFAULTS.width,
        height: int = DEFAULTS.height,
        video_fps: int = DEFAULTS.video_fps,
    ):
        if placement not in ("random", "grid"):
            raise ValueError(f"placement must be 'random' or 'grid', got {placement!r}")
        if obs_type not in ("state", "pixels_state"):
            raise ValueError(f"obs_type must be 'state' or 'pixels_state', got {obs_type!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if actuation_noise < 0:
            raise ValueError(f"actuation_noise must be >= 0, got {actuation_noise}")
        if video_fps < 1 or FPS % video_fps:
            raise ValueError(f"video_fps must divide the control rate {FPS}, got {video_fps}")
        self.task = task
        self.object = object_spec(task)
        self.placement = placement
        self.model_error_seed = model_error_seed
        self.actuation_noise = actuation_noise
        self.episode_length = episode_length
        self._max_episode_steps = episode_length  # LeRobot's eval loop reads this TimeLimit attribute
        self.obs_type = obs_type
        self.render_mode = render_mode
        self.camera, self.width, self.height = camera, width, height
        self._video_stride = FPS // video_fps

        self.model = build_model(task)
        self.data = mujoco.MjData(self.model)
        # Physics steps per action, from scene.xml's timestep (a whole number, or this raises).
        self.substeps = control_substeps(self.model, FPS)
        self.plate = plate_from_model(self.model)
        self.kinematics = Kinematics(model_error, model_error_seed)

        name2id = mujoco.mj_name2id
        self._arm_qpos = np.array(
            [self.model.jnt_qposadr[name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM_JOINTS]
        )
        self._open_qpos = self.model.jnt_qposadr[
            name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, OPENING_JOINT)
        ]
        # Home joints and opening: the MJCF's keyframe "home" (layout's HOME_POSE, solved once).
        home = self.model.key("home").qpos
        self._home_q, self._home_opening = home[self._arm_qpos].copy(), float(home[self._open_qpos])
        self._obj_qpos = self.model.jnt_qposadr[name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, "object_free")]
        self._obj_geom = name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "object")
        self._bottom_geoms = {name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in BOTTOM_STICK_GEOMS}
        self._top_geoms = {name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in TOP_STICK_GEOMS}
        self._rest_z = self.plate.top + self.object.half_size
        self._hold_steps = round(HOLD_TIME * FPS)
        self._renderer: mujoco.Renderer | None = None
        self._video_frame: tuple[int, np.ndarray] | None = None  # (step, frame) render() drew last

        self.action_space = gym.spaces.Box(
            low=np.array([*WORKSPACE_LOW, -1, -1, -1, -1, OPENING_RANGE[0]], dtype=np.float32),
            high=np.array([*WORKSPACE_HIGH, 1, 1, 1, 1, OPENING_RANGE[1]], dtype=np.float32),
            dtype=np.float32,
        )
        # LeRobot maps "agent_pos" to observation.state and "environment_state" (the object
        # position, also the state's last three) to observation.environment_state.
        spaces: dict[str, gym.Space] = {
            "agent_pos": gym.spaces.Box(-np.inf, np.inf, shape=(layout.STATE_DIM,), dtype=np.float64),
            "environment_state": gym.spaces.Box(
                -np.inf, np.inf, shape=(len(layout.OBJECT_NAMES),), dtype=np.float64
            ),
        }
        if obs_type == "pixels_state":
            # Keyed by camera, so LeRobot names the image observation.images.<camera>.
            image = gym.spaces.Box(0, 255, shape=(height, width, 3), dtype=np.uint8)
            spaces["pixels"] = gym.spaces.Dict({camera: image})
        self.observation_space = gym.spaces.Dict(spaces)
        self._steps = 0
        self._held = 0
        self._seed: int | None = None
        self._episode_rng = np.random.default_rng()

    @property
    def task_description(self) -> str:
        """The task string, as in the datasets; LeRobot's eval loop reads it."""
        return self.object.task

    # ----------------------------------------------------------------------------- state
    @property
    def arm_q(self) -> np.ndarray:
        """Measured arm joint angles (the encoders are exact; the model is not)."""
        return self.data.qpos[self._arm_qpos]

    @property
    def object_pos(self) -> np.ndarray:
        return self.data.qpos[self._obj_qpos : self._obj_qpos + 3].copy()

    @property
    def state(self) -> np.ndarray:
        """The 11-D state: tip pose by the believed model, the opening, the tracked object."""
        return self.kinematics.state(
            self.arm_q, self.data.qpos[self._open_qpos], self.data.qpos[self._obj_qpos : self._obj_qpos + 3]
        )

    def _observation(self) -> dict[str, np.ndarray]:
        state = self.state
        obs = {"agent_pos": state, "environment_state": state[layout.OBJECT]}
        if self.obs_type == "pixels_state":
            obs["pixels"] = {self.camera: self.camera_image()}
        return obs

    def _info(self, **extra: Any) -> dict[str, Any]:
        return {
            "is_success": self._held >= self._hold_steps,
            "object_xy": self._object_xy.copy(),
            "seed": self._seed,
            "model_error_seed": self.model_error_seed,
            "held_time": self._held / FPS,
            **extra,
        }

    # ----------------------------------------------------------------------------- reset
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # A seeded reset is reproducible by itself: it does not depend on earlier episodes.
        self._seed = int(seed) if seed is not None else int(self.np_random.integers(2**31))
        rng = np.random.default_rng(self._seed)
        options = options or {}
        # Draw the placement even when it is overridden, so the arm's jitter depends on the seed alone.
        xy = (
            self.plate.grid_xy(self._seed)
            if self.placement == "grid"
            else self.plate.random_xy(rng, PLACEMENT_MARGIN)
        )
        if "object_xy" in options:
            xy = np.asarray(options["object_xy"], dtype=np.float64).reshape(2)
        self._object_xy = xy

        mujoco.mj_resetData(self.model, self.data)
        q = np.clip(
            self._home_q + rng.normal(0.0, HOME_JITTER, 6), self.kinematics.lower, self.kinematics.upper
        )
        self.data.qpos[self._arm_qpos] = q
        self.data.qpos[self._open_qpos] = self._home_opening
        self.data.qpos[self._obj_qpos : self._obj_qpos + 3] = [xy[0], xy[1], self._rest_z]
        self.data.ctrl[:6] = q
        self.data.ctrl[6] = self._home_opening
        mujoco.mj_forward(self.model, self.data)
        self._episode_rng = rng
        self._steps = 0
        self._held = 0
        self._video_frame = None
        return self._observation(), self._info()

    # ----------------------------------------------------------------------------- step
    def _check_action(self, action: np.ndarray) -> np.ndarray:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (layout.ACTION_DIM,):
            raise ValueError(
                f"action must have shape ({layout.ACTION_DIM},) {layout.ACTION_NAMES}, got {action.shape}"
            )
        if not np.isfinite(action).all():
            bad = [name for name, ok in zip(layout.ACTION_NAMES, np.isfinite(action), strict=True) if not ok]
            raise ValueError(f"action has non-finite values in {bad}: {action.tolist()}")
        quat = action[layout.QUAT]
        if math.sqrt(quat.dot(quat)) < 1e-6:  # np.linalg.norm's computation, without its wrapper
            raise ValueError(f"action quaternion {quat.tolist()} has zero norm")
        return action

    def step(self, action):
        # The small-array work below uses the NumPy calls that compute the same floats as the
        # obvious ones at a fraction of their overhead (minimum/maximum with the bound first is
        # np.clip, also for a signed zero); tests/test_sim_trajectories.py checks it bit for bit.
        action = self._check_action(action)
        q_target, opening, clamped, ik_residual = self.kinematics.joint_targets(action, self.arm_q)
        if self.actuation_noise > 0:
            q_target += self._episode_rng.normal(0.0, self.actuation_noise, 6)
        self.data.ctrl[:6] = q_target
        self.data.ctrl[6] = opening

        instabilities = self._instability_count()
        mujoco.mj_step(self.model, self.data, nstep=self.substeps)  # the same as single steps
        physics_error = bool(
            self._instability_count() > instabilities
            or not np.isfinite(self.data.qpos).all()
            or not np.isfinite(self.data.qvel).all()
        )
        self._steps += 1
        if physics_error:
            # The state is meaningless now: report a failed, terminated episode; reset() recovers.
            mujoco.mj_resetData(self.model, self.data)
            mujoco.mj_forward(self.model, self.data)
            self._held = 0
        elif self._object_held():
            self._held += 1
        else:
            self._held = 0
        success = self._held >= self._hold_steps
        terminated = success or physics_error
        truncated = not terminated and self._steps >= self.episode_length
        info = self._info(clamped=clamped, ik_residual=ik_residual, physics_error=physics_error)
        return self._observation(), float(success), terminated, truncated, info

    def _instability_count(self) -> int:
        # MuJoCo resets the data itself on a bad qpos/qvel (leaving finite values), so its
        # warning counters, not only NaNs, tell that the simulation blew up.
        return int(self.data.warning.number[_INSTABILITY_WARNINGS].sum())

    def _object_held(self) -> bool:
        """Touching both sticks and lifted: what "held in the air" means for success."""
        if self.data.qpos[self._obj_qpos + 2] - self._rest_z < LIFT_HEIGHT:
            return False
        pairs = self.data.contact.geom[: self.data.ncon]  # (ncon, 2) geom ids of each contact
        touching = set(pairs[(pairs == self._obj_geom).any(axis=1)].ravel().tolist())
        return not touching.isdisjoint(self._bottom_geoms) and not touching.isdisjoint(self._top_geoms)

    # ----------------------------------------------------------------------------- render
    def camera_image(self) -> np.ndarray:
        """The camera's image of the current state (``width`` x ``height``), drawn now."""
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        self._renderer.update_scene(self.data, camera=self.camera)
        return self._renderer.render()

    def render(self) -> np.ndarray | None:
        """The video frame (gymnasium's ``render``; None without a render mode): the camera image,
        drawn anew every ``FPS / video_fps`` steps and repeated in between, so a video keeps the
        env's ``render_fps`` timing at a fraction of the drawing (software OpenGL: ~10 ms a frame)."""
        if self.render_mode is None:
            return None
        step = self._steps - self._steps % self._video_stride
        if self._video_frame is None or self._video_frame[0] != step:
            self._video_frame = (step, self.camera_image())
        return self._video_frame[1]

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
