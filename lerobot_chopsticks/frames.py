"""Robot-centric and object-centric frames of reference (paper Sec. II-A), in one place.

In the robot frame (the dataset's and the robot's) positions are in the robot base frame. In the
object frame the object's position is the origin: the tip position of every state (each frame of a
history relative to its own object position) and the target position of the action (relative to the
current object position) have the object position subtracted; orientation, opening and the object's
own position stay as they are, so the state transform is invertible on its own and the policy still
knows where on the plate it is working.

The pre-processor step :class:`PolicyFrameProcessorStep` moves the state (and, in training, the
action) into the policy's frame and caches the origin; the post-processor step
:class:`RobotFrameProcessorStep` adds the origin back to the predicted action before it goes to the
robot. They subclass LeRobot's ``RelativeActionsProcessorStep`` / ``AbsoluteActionsProcessorStep``
pair only so that ``lerobot.policies.make_pre_post_processors(pretrained_path=...)`` re-links the two
after loading a checkpoint (see ``_reconnect_relative_absolute_steps`` there); none of the parents'
relative-action behaviour is used.

This module depends on :mod:`lerobot_chopsticks.layout` and LeRobot's processor machinery only.
The policies' config base (``policies/config_base.py``) and the statistics of the transformed
training states (``policies/common/stats.py``) build on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from lerobot.configs import PipelineFeatureType, PolicyFeature, PreTrainedConfig
from lerobot.lerobot_types import EnvTransition, PolicyAction, TransitionKey
from lerobot.processor import (
    AbsoluteActionsProcessorStep,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    RelativeActionsProcessorStep,
)
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines
from lerobot.utils.constants import OBS_STATE

from lerobot_chopsticks.layout import OBJECT, POS, STATE_DIM

FRAMES: tuple[str, ...] = ("robot", "object")


def check_frame(frame: str) -> None:
    if frame not in FRAMES:
        raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")


def state_to_object_frame(state: torch.Tensor) -> torch.Tensor:
    """States (..., 11), each frame with its own object position as origin (a copy)."""
    out = state.clone()
    out[..., POS] -= state[..., OBJECT]
    return out


def state_from_object_frame(state: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`state_to_object_frame`."""
    out = state.clone()
    out[..., POS] += state[..., OBJECT]
    return out


def current_object_position(state: torch.Tensor) -> torch.Tensor:
    """The origin of the object frame, (B, 3), from batched states (B, 11) or histories (B, T, 11)."""
    current = state[:, -1] if state.ndim == 3 else state
    return current[:, OBJECT]


def action_to_object_frame(action: torch.Tensor, origin: torch.Tensor) -> torch.Tensor:
    """Target poses (B, 8) relative to ``origin`` (B, 3) (a copy)."""
    out = action.clone()
    out[..., POS] -= origin.to(action)
    return out


def action_from_object_frame(action: torch.Tensor, origin: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`action_to_object_frame`."""
    out = action.clone()
    out[..., POS] += origin.to(action)
    return out


class _FrameStep:
    """What the two frame steps share: their one setting and unchanged features."""

    frame: str

    def __post_init__(self) -> None:
        check_frame(self.frame)

    def get_config(self) -> dict[str, Any]:
        return {"frame": self.frame}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features


@ProcessorStepRegistry.register("chopsticks_policy_frame")
@dataclass
class PolicyFrameProcessorStep(_FrameStep, RelativeActionsProcessorStep):
    """Pre-processor: robot frame -> ``frame``, for ``observation.state`` and (if present) ``action``.

    Caches the origin (the current object position) for the paired :class:`RobotFrameProcessorStep`.
    With ``frame="robot"`` it passes everything through.
    """

    frame: str = "robot"

    def __call__(self, transition: EnvTransition) -> EnvTransition:
        observation = transition.get(TransitionKey.OBSERVATION) or {}
        state = observation.get(OBS_STATE)
        if self.frame == "robot" or state is None:
            return transition
        if state.shape[-1] != STATE_DIM:
            raise ValueError(
                f"{OBS_STATE} must have {STATE_DIM} values per frame, got shape {tuple(state.shape)}"
            )
        origin = current_object_position(state)
        self._last_state = origin
        new_transition = transition.copy()
        new_transition[TransitionKey.OBSERVATION] = {**observation, OBS_STATE: state_to_object_frame(state)}
        action = transition.get(TransitionKey.ACTION)
        if action is not None:
            new_transition[TransitionKey.ACTION] = action_to_object_frame(action, origin)
        return new_transition


@ProcessorStepRegistry.register("chopsticks_robot_frame")
@dataclass
class RobotFrameProcessorStep(_FrameStep, AbsoluteActionsProcessorStep):
    """Post-processor: the predicted action from ``frame`` back to the robot frame.

    Reads the origin cached by its paired :class:`PolicyFrameProcessorStep` (``relative_step``).
    """

    frame: str = "robot"

    def __call__(self, transition: EnvTransition) -> EnvTransition:
        action = transition.get(TransitionKey.ACTION)
        if self.frame == "robot" or action is None:
            return transition
        origin = self.relative_step.get_cached_state() if self.relative_step is not None else None
        if origin is None:
            raise RuntimeError(
                "RobotFrameProcessorStep has no object position: run the policy's pre-processor "
                "(with its PolicyFrameProcessorStep) on the observation first"
            )
        if origin.shape[0] != action.shape[0]:
            raise RuntimeError(
                f"the action batch ({action.shape[0]}) does not match the last pre-processed "
                f"observation batch ({origin.shape[0]})"
            )
        new_transition = transition.copy()
        new_transition[TransitionKey.ACTION] = action_from_object_frame(action, origin)
        return new_transition


def make_frame_pre_post_processors(
    config: PreTrainedConfig,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """The processor pair of the chopsticks policies (``config.frame`` selects the frame).

    Pre: rename -> batch -> robot-to-policy frame -> device -> normaliser; post: unnormaliser ->
    policy-to-robot frame -> cpu. The policies normalise inside the model with the statistics of the
    frame-transformed states (``policies/common/stats.py``), so the normaliser steps use IDENTITY and
    hold no statistics; they are there because ``lerobot-train`` (resume, fine-tuning) overrides
    them by name.
    """
    steps = make_default_policy_processor_steps(config, dataset_stats=None)
    to_policy_frame = PolicyFrameProcessorStep(frame=config.frame)
    return make_policy_processor_pipelines(
        input_steps=[
            steps.rename_observations,
            steps.add_batch_dim,
            to_policy_frame,
            steps.to_device,
            steps.normalize,
        ],
        output_steps=[
            steps.unnormalize,
            RobotFrameProcessorStep(frame=config.frame, relative_step=to_policy_frame),
            steps.to_cpu,
        ],
    )
