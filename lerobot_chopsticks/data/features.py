"""The dataset's features, built the way ``lerobot-record`` builds them, in one place.

``lerobot-record --robot.type=chopsticks`` turns the robot's ``observation_features`` /
``action_features`` into dataset features with ``hw_to_dataset_features``; collection and
conversion call :func:`dataset_features`, which does exactly that with the names from
``layout.py``, so recorded, collected and converted data share one schema and can be mixed.
Cheap to import (robot configs import it): LeRobot's feature utilities, which pull in torch,
are imported when :func:`dataset_features` runs.
"""

from __future__ import annotations

from lerobot_chopsticks.layout import ACTION_NAMES, STATE_NAMES

FPS = 100  # the paper records and commands at 100 Hz (Appendix A)
ROBOT_TYPE = "chopsticks"
CAMERA = "front"  # the scene camera rendered by --video -> "observation.images.front"


def observation_hw_features(camera_shape: tuple[int, int, int] | None = None) -> dict[str, type | tuple]:
    """A robot's ``observation_features``: the 11 named state floats, plus the camera (H, W, 3) if any."""
    features: dict[str, type | tuple] = dict.fromkeys(STATE_NAMES, float)
    if camera_shape is not None:
        features[CAMERA] = tuple(camera_shape)
    return features


def action_hw_features() -> dict[str, type]:
    """A robot's ``action_features``: the 8 named target-pose floats."""
    return dict.fromkeys(ACTION_NAMES, float)


def dataset_features(camera_shape: tuple[int, int, int] | None = None, use_video: bool = True) -> dict:
    """``observation.state`` (11, float32, named), ``action`` (8, float32, named) and optionally
    ``observation.images.front`` (video, or image if ``use_video`` is false)."""
    from lerobot.utils.constants import ACTION, OBS_STR
    from lerobot.utils.feature_utils import hw_to_dataset_features

    return {
        **hw_to_dataset_features(action_hw_features(), ACTION, use_video),
        **hw_to_dataset_features(observation_hw_features(camera_shape), OBS_STR, use_video),
    }
