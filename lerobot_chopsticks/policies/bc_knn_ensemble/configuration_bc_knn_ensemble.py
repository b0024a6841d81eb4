"""Config of ``bc_knn_ensemble``: BC, or k-NN where the state is far from the demonstrations (paper Sec. II-C)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import PreTrainedConfig

from lerobot_chopsticks.policies.common.settings import BCSettings, KnnSettings
from lerobot_chopsticks.policies.config_base import FramePolicyConfig

SWITCHES = ("distance", "disagreement", "either", "stall")  # BCKnnEnsembleConfig.switch


@dataclass
class EnsembleBCSettings(BCSettings):
    """The ensemble's BC part: the paper's BC with noise."""

    noise_eta: float = 0.1


@dataclass
class EnsembleKnnSettings(KnnSettings):
    """The ensemble's k-NN part, in the object frame: where the object lies on the plate weighs little."""

    object_weight: float = 1.0


@PreTrainedConfig.register_subclass("bc_knn_ensemble")
@dataclass
class BCKnnEnsembleConfig(FramePolicyConfig):
    """The paper's ensemble; one ``lerobot-train`` run trains the BC part and indexes the k-NN part.

    It follows the BC action iff the mean distance to the k nearest neighbours is below ``alpha``,
    else the k-NN action. ``alpha = None`` (default): calibrated when the index is finalised (before
    every checkpoint) as the ``alpha_quantile`` quantile of that mean distance over frames of a
    random ``alpha_holdout_fraction`` of the indexed episodes, queried against the other episodes;
    the value is saved in the checkpoint. A number fixes ``alpha`` (also at eval time, e.g.
    ``--policy.alpha=0.2``). Defaults are the paper's agent: object frame, BC with noise.

    ``switch`` picks the rule (issue #29): ``distance`` is the paper's above; ``disagreement``
    follows the k-NN iff its target position and the BC's are ``disagreement_m`` or more apart,
    which can fire inside the data, where the distance cannot; ``either`` follows the k-NN when
    either rule says so. ``stall`` turns the roles round: the k-NN until the robot has stalled
    (its tip, in the robot frame, within ``stall_m`` and the opening within ``stall_rad`` over
    ``stall_steps`` consecutive steps: the demonstrations never hold still for 50, and most of the
    k-NN's failures end so), then the BC for the rest of the episode.
    """

    frame: str = "object"
    # Own classes rather than default_factory overrides: draccus fills a partly given nested
    # config (e.g. only --policy.bc.hidden_dims) from the class defaults.
    bc: EnsembleBCSettings = field(default_factory=EnsembleBCSettings)
    knn: EnsembleKnnSettings = field(default_factory=EnsembleKnnSettings)
    alpha: float | None = None
    alpha_quantile: float = 0.95
    alpha_holdout_fraction: float = 0.1
    switch: str = "distance"
    disagreement_m: float = 0.003
    stall_steps: int = 100
    stall_m: float = 0.001
    stall_rad: float = 0.005

    def __post_init__(self) -> None:
        super().__post_init__()
        self.bc.check_bc_settings()
        self.knn.check_knn_settings()
        if self.alpha is not None and self.alpha < 0:
            raise ValueError(f"alpha must be >= 0 or None (calibrate), got {self.alpha}")
        if not 0.0 < self.alpha_quantile <= 1.0:
            raise ValueError(f"alpha_quantile must be in (0, 1], got {self.alpha_quantile}")
        if not 0.0 < self.alpha_holdout_fraction < 1.0:
            raise ValueError(f"alpha_holdout_fraction must be in (0, 1), got {self.alpha_holdout_fraction}")
        if self.switch not in SWITCHES:
            raise ValueError(f"switch must be one of {', '.join(SWITCHES)}, got {self.switch!r}")
        if not self.disagreement_m > 0:
            raise ValueError(f"disagreement_m must be > 0, got {self.disagreement_m}")
        if self.stall_steps < 2:
            raise ValueError(f"stall_steps must be >= 2, got {self.stall_steps}")
        if not (self.stall_m > 0 and self.stall_rad > 0):
            raise ValueError(f"stall_m and stall_rad must be > 0, got {self.stall_m}, {self.stall_rad}")
