"""The dataset's features, built the way ``lerobot-record`` builds them, in one place.

``lerobot-record --robot.type=chopsticks`` turns the robot's ``observation_features`` /
``action_features`` (``layout.observation_hw_features`` / ``layout.action_hw_features``) into
dataset features with ``hw_to_dataset_features``; collection and conversion call
:func:`dataset_features`, which does exactly that with the names from ``layout.py``, so recorded, collected and converted data share one schema and can be mixed.
Beside the paper's 11-D ``observation.state`` the datasets carry the object position again as
``observation.environment_state``: LeRobot's ACT and Diffusion Policy need an image or that key.
``lerobot-record`` cannot build it (it folds every float into ``observation.state``), so its
recordings get it from ``lerobot-chopsticks upgrade`` (``data/upgrade.py``).
Cheap to import: LeRobot's feature utilities, which pull in torch,
are imported when :func:`dataset_features` runs.
"""

from __future__ import annotations

from lerobot_chopsticks.layout import OBJECT_NAMES, action_hw_features, observation_hw_features

ROBOT_TYPE = "chopsticks"


def environment_state_feature() -> dict:
    """``observation.environment_state``: the object position (3, float32, m), named as in the state.

    Same names as the state's last three, so LeRobot's ``build_dataset_frame`` fills both from one
    robot observation."""
    return {"dtype": "float32", "shape": (len(OBJECT_NAMES),), "names": list(OBJECT_NAMES)}


def dataset_features(camera_shape: tuple[int, int, int] | None = None, use_video: bool = True) -> dict:
    """``action`` (8, float32, named), ``observation.state`` (11, float32, named),
    ``observation.environment_state`` (3, float32, named) and optionally
    ``observation.images.front`` (video, or image if ``use_video`` is false)."""
    from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STR
    from lerobot.utils.feature_utils import hw_to_dataset_features

    return {
        **hw_to_dataset_features(action_hw_features(), ACTION, use_video),
        **hw_to_dataset_features(observation_hw_features(camera_shape), OBS_STR, use_video),
        OBS_ENV_STATE: environment_state_feature(),
    }
