"""The chopstick robot as a LeRobot ``Robot``, with the MuJoCo simulation as its backend.

It behaves like a physical robot to LeRobot's loops: ``get_observation()`` reads the current
state without moving anything, ``send_action()`` commands a target pose which the robot tracks
for one control period (1/fps s of simulated time); the caller paces the loop in real time.

Scene resets (robot back near its home configuration, object re-placed): at ``connect()`` with
``seed`` (or at ``object_xy``), and whenever an action carries a truthy ``scene.reset`` key, with
the next seed. A reset action moves nothing else; see docs/ROBOT.md.
"""

from __future__ import annotations

import logging
import os
import threading
from functools import cached_property

import numpy as np
from lerobot.lerobot_types import RobotAction, RobotObservation
from lerobot.robots.robot import Robot
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_chopsticks.devices import NothingToCalibrate, pose_target
from lerobot_chopsticks.layout import (
    ACTION_NAMES,
    CAMERA,
    FPS,
    STATE_NAMES,
    action_hw_features,
    observation_hw_features,
)

from .config_chopsticks import SCENE_RESET, ChopsticksRobotConfig

logger = logging.getLogger(__name__)
VIEWER_CLOSE_TIMEOUT_S = 5.0


class ChopsticksRobot(NothingToCalibrate, Robot):
    config_class = ChopsticksRobotConfig
    name = "chopsticks"

    def __init__(self, config: ChopsticksRobotConfig):
        super().__init__(config)
        self.config = config
        if config.episode_files:
            from lerobot_chopsticks.data.episode_files import close_each_episode

            close_each_episode()
        self.steps_per_action = FPS // config.fps
        self.env = None  # ChopsticksEnv while connected
        self._viewer = None  # mujoco.viewer.Handle with --robot.viewer=true
        self._viewer_thread: threading.Thread | None = None  # the viewer's window and render loop
        self.scene_seed: int | None = None
        self._state: np.ndarray | None = None
        # lerobot-record sizes its image writers by len(robot.cameras).
        self.cameras: dict[str, tuple[int, int, int]] = (
            {CAMERA: (config.camera_height, config.camera_width, 3)} if config.camera else {}
        )

    @cached_property
    def observation_features(self) -> dict[str, type | tuple]:
        return observation_hw_features(self.cameras.get(CAMERA))

    @cached_property
    def action_features(self) -> dict[str, type]:
        return action_hw_features()

    @property
    def is_connected(self) -> bool:
        return self.env is not None

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        from lerobot_chopsticks.sim.env import ChopsticksEnv  # MuJoCo only once connecting

        c = self.config
        if c.viewer and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise RuntimeError(
                f"{self}: --robot.viewer=true needs a display (DISPLAY or WAYLAND_DISPLAY is unset); "
                "run without it, or under a display server (e.g. xvfb-run)"
            )
        self.env = ChopsticksEnv(
            task=c.task,
            placement=c.placement,
            model_error=c.model_error,
            model_error_seed=c.model_error_seed,
            actuation_noise=c.actuation_noise,
            render_mode="rgb_array" if c.camera else None,
            camera=c.camera or "front",
            width=c.camera_width,
            height=c.camera_height,
        )
        seed = c.seed if c.seed is not None else int(np.random.default_rng().integers(2**31))
        options = {"object_xy": c.object_xy} if c.object_xy is not None else None
        self._reset_scene(seed, options)
        if c.viewer:
            self._open_viewer()
        logger.info(f"{self} connected (sim backend, {c.task}, {c.fps} Hz).")

    def _open_viewer(self) -> None:
        """MuJoCo's passive viewer: it shows the simulation's state; the loop keeps stepping it."""
        import mujoco.viewer

        # The handle does not expose the viewer's thread, which must have ended before the
        # interpreter exits (GLFW segfaults otherwise): find it as the thread the launch started.
        before = set(threading.enumerate())
        self._viewer = mujoco.viewer.launch_passive(self.env.model, self.env.data)
        self._viewer_thread = next((t for t in threading.enumerate() if t not in before and t.daemon), None)

    def _sync_viewer(self) -> None:
        """Show the new state; once the operator has closed the window, go on without it."""
        if self._viewer.is_running():
            self._viewer.sync()
        else:
            logger.warning(f"{self}: the viewer window was closed; the robot goes on without it")
            self._close_viewer()

    def _close_viewer(self) -> None:
        self._viewer.close()
        self._viewer = None
        if self._viewer_thread is not None:
            self._viewer_thread.join(timeout=VIEWER_CLOSE_TIMEOUT_S)
            if self._viewer_thread.is_alive():
                logger.warning(f"{self}: the viewer did not close within {VIEWER_CLOSE_TIMEOUT_S} s")
            self._viewer_thread = None

    def _reset_scene(self, seed: int, options: dict | None = None) -> None:
        obs, info = self.env.reset(seed=seed, options=options)
        self.scene_seed = seed
        self._state = obs["agent_pos"]
        logger.info(f"{self} scene reset: seed={seed}, object_xy={info['object_xy'].round(4).tolist()}")

    @check_if_not_connected
    def get_observation(self) -> RobotObservation:
        obs: RobotObservation = dict(zip(STATE_NAMES, self._state.tolist(), strict=True))
        if self.cameras:
            obs[CAMERA] = self.env.camera_image()
        return obs

    @check_if_not_connected
    def send_action(self, action: RobotAction) -> RobotAction:
        """Track the target pose for one control period; return the target as applied.

        An action with a truthy ``scene.reset`` resets the scene instead and returns ``{}``.
        """
        if action.get(SCENE_RESET):
            self._reset_scene(self.scene_seed + 1)
            return {}
        # The env rejects non-finite values.
        target = pose_target(self, action, {*self.observation_features, SCENE_RESET})
        for _ in range(self.steps_per_action):
            obs, _, _, _, info = self.env.step(target)
            if info["physics_error"]:
                raise RuntimeError(
                    f"{self}: the MuJoCo simulation became unstable (scene seed {self.scene_seed}); "
                    f"last target {dict(zip(ACTION_NAMES, target.tolist(), strict=True))}"
                )
        self._state = obs["agent_pos"]
        if self._viewer is not None:
            self._sync_viewer()
        return dict(zip(ACTION_NAMES, target.tolist(), strict=True))

    @check_if_not_connected
    def disconnect(self) -> None:
        if self._viewer is not None:
            self._close_viewer()
        self.env.close()
        self.env = None
        logger.info(f"{self} disconnected.")
