"""Config of ``knn``: k-nearest-neighbour imitation over the demonstration frames (paper Appendix B)."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import PreTrainedConfig

from lerobot_chopsticks.frames import FramePolicyConfig


@dataclass
class KnnSettings:
    """The k-NN's input, distance and vote (shared with ``bc_knn_ensemble``).

    Input: the last ``n_history`` end-effector poses (the state history; ``modeling_knn`` says
    where it comes from) and the current object position. Squared
    distance = sum over the history of [``position_weight`` * squared tip distance (m^2) +
    ``rotation_weight`` * (1 - <q, q'>^2) + ``opening_weight`` * squared opening difference
    (rad^2)] + ``object_weight`` * squared object distance (m^2): the BC loss's form with its own
    weights. The ``k`` nearest demonstration frames vote for the action with weights 1 / distance.
    """

    k: int = 5
    n_history: int = 3
    position_weight: float = 100.0
    rotation_weight: float = 1.0
    opening_weight: float = 0.25
    object_weight: float = 100.0

    def check_knn_settings(self) -> None:
        if self.k < 1:
            raise ValueError(f"k must be >= 1, got {self.k}")
        if self.n_history < 1:
            raise ValueError(f"n_history must be >= 1, got {self.n_history}")
        weights = {
            "position_weight": self.position_weight,
            "rotation_weight": self.rotation_weight,
            "opening_weight": self.opening_weight,
            "object_weight": self.object_weight,
        }
        for name, value in weights.items():
            if value < 0:
                raise ValueError(f"{name} must be >= 0, got {value}")


@PreTrainedConfig.register_subclass("knn")
@dataclass
class KnnConfig(FramePolicyConfig, KnnSettings):
    """k-NN policy; ``lerobot-train`` builds its index (see ``modeling_knn``).

    ``optimizer_lr`` is unused: LeRobot's training loop needs an optimizer, which has nothing to do.
    """

    def __post_init__(self) -> None:
        super().__post_init__()
        self.check_knn_settings()
