"""Processor step: end-effector deltas of LeRobot's ``keyboard_ee`` / ``gamepad`` -> absolute 8-D pose targets.

Those teleoperators report ``delta_x, delta_y, delta_z`` (in [-1, 1], along the robot base axes)
and ``gripper`` (0 close, 1 stay, 2 open). The step integrates them into a target pose that
starts at the robot's observed pose (or at ``start_pose`` when the pipeline gets no observation),
keeps the orientation, and stays inside the simulation's workspace. Use it in a
``RobotProcessorPipeline`` given to ``record()`` / ``teleop_loop()``; the ``chopsticks_keyboard``
and ``chopsticks_gamepad`` teleoperators apply it themselves so that the CLIs, which have no
processor options, work too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from lerobot.configs import PipelineFeatureType, PolicyFeature
from lerobot.lerobot_types import RobotAction
from lerobot.processor import ProcessorStepRegistry, RobotActionProcessorStep, TransitionKey

from lerobot_chopsticks.layout import (
    ACTION_NAMES,
    OPENING,
    OPENING_RANGE,
    POS,
    WORKSPACE_HIGH,
    WORKSPACE_LOW,
)

DELTA_KEYS = ("delta_x", "delta_y", "delta_z")
GRIPPER_KEY = "gripper"
GRIPPER_STAY = 1.0


@ProcessorStepRegistry.register("chopsticks_delta_to_pose_target")
@dataclass
class DeltaToPoseTarget(RobotActionProcessorStep):
    step_m: float = 0.001  # m per frame at delta 1
    opening_step: float = 0.004  # rad per frame while opening or closing
    start_pose: list[float] | None = None  # used when the transition has no observed pose

    _target: np.ndarray | None = field(default=None, init=False, repr=False)

    def action(self, action: RobotAction) -> RobotAction:
        missing = [key for key in DELTA_KEYS if key not in action]
        if missing:
            raise ValueError(f"DeltaToPoseTarget: action lacks {missing}; got keys {sorted(action)}")
        if self._target is None:
            self._target = self._initial_target()
        delta = np.array([float(action.pop(key)) for key in DELTA_KEYS])
        gripper = float(action.pop(GRIPPER_KEY, GRIPPER_STAY))
        self._target[POS] = np.clip(
            self._target[POS] + self.step_m * np.clip(delta, -1, 1), WORKSPACE_LOW, WORKSPACE_HIGH
        )
        opening = self._target[OPENING] + self.opening_step * np.sign(gripper - GRIPPER_STAY)
        self._target[OPENING] = np.clip(opening, *OPENING_RANGE)
        return {**action, **dict(zip(ACTION_NAMES, self._target.tolist(), strict=True))}

    def _initial_target(self) -> np.ndarray:
        observation = self.transition.get(TransitionKey.OBSERVATION) or {}
        if all(name in observation for name in ACTION_NAMES):
            return np.array([float(observation[name]) for name in ACTION_NAMES])
        if self.start_pose is not None:
            return np.array(self.start_pose, dtype=np.float64)
        raise ValueError("DeltaToPoseTarget needs the robot's observed pose or a start_pose to start from")

    def get_config(self) -> dict:
        return {"step_m": self.step_m, "opening_step": self.opening_step, "start_pose": self.start_pose}

    def reset(self) -> None:
        """Forget the target: the next action starts again from the observed (or start) pose."""
        self._target = None

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        action_features = features[PipelineFeatureType.ACTION]
        for key in (*DELTA_KEYS, GRIPPER_KEY):
            action_features.pop(key, None)
        for name in ACTION_NAMES:
            action_features.setdefault(name, float)
        return features
