"""LeRobot ``EnvConfig`` of the chopsticks pick task: ``lerobot-eval --env.type=chopsticks``."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from lerobot_chopsticks.env_settings import DEFAULTS
from lerobot_chopsticks.layout import ACTION_DIM, FPS, OBJECT_NAMES, STATE_DIM
from lerobot_chopsticks.objects import OBJECTS

GYM_ID = "lerobot_chopsticks/ChopsticksPick-v0"
PLACEMENTS = ("random", "grid")
OBS_TYPES = ("state", "pixels_state")


@EnvConfig.register_subclass("chopsticks")
@dataclass
class ChopsticksEnvConfig(EnvConfig):
    """Pick up ``task`` (cube, ball20, ball14) with the chopsticks; see ``lerobot_chopsticks.sim.env``.

    ``placement="grid"`` puts the object at the centre of cell ``seed mod 25`` of the plate's
    5 x 5 grid (the paper's protocol: 25 consecutive seeds visit every cell once). The defaults
    are lerobot_chopsticks.env_settings', but for the placement: the evaluation's grid.
    """

    # the object: cube, ball20 or ball14
    task: str | None = DEFAULTS.task
    # control rate (Hz)
    fps: int = FPS
    # grid: the object at cell seed mod 25 of the plate; random: anywhere on the plate
    placement: str = "grid"
    # scale of the believed kinematic model's error (0: exact)
    model_error: float = DEFAULTS.model_error
    # which simulated robot
    model_error_seed: int = DEFAULTS.model_error_seed
    # std of the joint-target noise (rad)
    actuation_noise: float = DEFAULTS.actuation_noise
    # steps before a timeout (100 Hz)
    episode_length: int = DEFAULTS.episode_length
    # state, or pixels_state (adds the camera image)
    obs_type: str = DEFAULTS.obs_type
    # gymnasium render mode
    render_mode: str = "rgb_array"
    # the rendered camera
    camera: str = DEFAULTS.camera
    # rendered image width (px)
    observation_width: int = DEFAULTS.width
    # rendered image height (px)
    observation_height: int = DEFAULTS.height
    # rate of new frames in render()'s videos (Hz, divides fps; frames repeat in between)
    video_fps: int = DEFAULTS.video_fps
    # the env's observation and action features (LeRobot's EnvConfig)
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(STATE_DIM,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(len(OBJECT_NAMES),)),
        }
    )
    # env keys -> dataset keys (LeRobot's EnvConfig)
    features_map: dict[str, str] = field(
        default_factory=lambda: {ACTION: ACTION, "agent_pos": OBS_STATE, "environment_state": OBS_ENV_STATE}
    )

    def __post_init__(self):
        # Checked here, not by the env: the parser then prints this message alone, before any work.
        for name, value, allowed in (
            ("task", self.task, tuple(OBJECTS)),
            ("placement", self.placement, PLACEMENTS),
            ("obs_type", self.obs_type, OBS_TYPES),
        ):
            if value not in allowed:
                raise ValueError(f"env.{name} must be one of {', '.join(allowed)}; got {value!r}")
        if self.obs_type == "pixels_state":
            # The env returns {"pixels": {camera: image}}; the datasets call it observation.images.<camera>.
            key = f"pixels/{self.camera}"
            self.features[key] = PolicyFeature(
                type=FeatureType.VISUAL, shape=(self.observation_height, self.observation_width, 3)
            )
            self.features_map[key] = f"{OBS_IMAGES}.{self.camera}"

    @property
    def package_name(self) -> str:
        return "lerobot_chopsticks"

    @property
    def gym_id(self) -> str:
        return GYM_ID

    @property
    def gym_kwargs(self) -> dict:
        return {
            "task": self.task,
            "placement": self.placement,
            "model_error": self.model_error,
            "model_error_seed": self.model_error_seed,
            "actuation_noise": self.actuation_noise,
            "episode_length": self.episode_length,
            "obs_type": self.obs_type,
            "render_mode": self.render_mode,
            "camera": self.camera,
            "width": self.observation_width,
            "height": self.observation_height,
            "video_fps": self.video_fps,
        }
