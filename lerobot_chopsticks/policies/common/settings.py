"""The settings of the policies' common core, config classes only (cheap to import: the policy
configs, which the package registers on import, build on them).

:class:`PoseWeights`, the weights of the pose error, is shared by the BC loss
(:class:`BCSettings`) and the k-NN distance (:class:`KnnSettings`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot_chopsticks.layout import STATE_NAMES


@dataclass
class PoseWeights:
    """Weights of the error between two poses (tip position, quaternion, opening).

    Error = ``position_weight`` * squared tip-position error (m^2) + ``rotation_weight`` * rotation
    difference (1 - <q, q'>^2 = sin^2(angle / 2), sign-invariant) + ``opening_weight`` * squared
    opening error (rad^2). The defaults weigh 1 mm of position error about like 1 degree of rotation
    or of opening error. The BC loss (:mod:`~lerobot_chopsticks.policies.common.bc`) and the k-NN
    distance (:mod:`~lerobot_chopsticks.policies.common.knn`) have this form, each with its own
    weights (the k-NN adds the object's).
    """

    position_weight: float = 100.0
    rotation_weight: float = 1.0
    opening_weight: float = 0.25

    def check_pose_weights(self, **more: float) -> None:
        """Every weight (the three above, then ``more``, by name) must be >= 0."""
        weights = {
            "position_weight": self.position_weight,
            "rotation_weight": self.rotation_weight,
            "opening_weight": self.opening_weight,
            **more,
        }
        for name, value in weights.items():
            if value < 0:
                raise ValueError(f"{name} must be >= 0, got {value}")


@dataclass
class BCSettings(PoseWeights):
    """The BC network, its loss and its noise injection (shared with ``bc_knn_ensemble``).

    Loss: the pose error of :class:`PoseWeights` between the predicted and the demonstrated target
    pose (``position_weight``, ``rotation_weight``, ``opening_weight``, inherited).

    Noise: in every training batch a fraction ``noise_fraction`` of the samples get their state
    replaced by ``state + eps``, ``eps ~ N(0, diag(noise_eta * sigma_hat))`` (std per dimension,
    ``sigma_hat`` = std of the training states in the policy's frame), labels unchanged;
    ``noise_eta = 0`` is plain BC. ``noise_dims``: names of the state dimensions that get noise
    (layout.STATE_NAMES; default all). ``opening_noise_eta``: the opening's own eta (default
    ``noise_eta``): the demonstrations hold the opening constant until the grasp, so the paper's
    0.1 of its spread (~3 mrad) is smaller than the drift it has to correct
    (docs/BC_EXPLORATIONS.md).

    ``residual_pose``: the network outputs the command's difference from the state's pose
    (position and quaternion; the opening stays absolute, a residual would copy it), so it learns
    the few-mm lead of the command rather than the identity. Off: the paper's network.
    """

    hidden_dims: list[int] = field(default_factory=lambda: [64, 32])
    noise_eta: float = 0.0
    noise_fraction: float = 0.2
    noise_dims: list[str] | None = None
    opening_noise_eta: float | None = None
    residual_pose: bool = False

    def check_bc_settings(self) -> None:
        if not self.hidden_dims or any(h <= 0 for h in self.hidden_dims):
            raise ValueError(f"hidden_dims must be positive widths, got {self.hidden_dims}")
        self.check_pose_weights()
        if self.noise_eta < 0:
            raise ValueError(f"noise_eta must be >= 0, got {self.noise_eta}")
        if not 0.0 <= self.noise_fraction <= 1.0:
            raise ValueError(f"noise_fraction must be in [0, 1], got {self.noise_fraction}")
        if self.opening_noise_eta is not None and (self.opening_noise_eta < 0 or self.noise_eta <= 0):
            raise ValueError(
                f"opening_noise_eta must be >= 0 and needs noise_eta > 0, got "
                f"opening_noise_eta={self.opening_noise_eta}, noise_eta={self.noise_eta}"
            )
        unknown = sorted(set(self.noise_dims or ()) - set(STATE_NAMES))
        if unknown:
            raise ValueError(f"noise_dims: unknown state dimensions {unknown}; known: {list(STATE_NAMES)}")


@dataclass
class KnnSettings(PoseWeights):
    """The k-NN's input, distance and vote (shared with ``bc_knn_ensemble``).

    Input: the last ``n_history`` end-effector poses (the state history; ``common/knn.py`` says
    where it comes from) and the current object position. Squared distance = sum over the history
    of the pose error of :class:`PoseWeights` (``position_weight``, ``rotation_weight``,
    ``opening_weight``, inherited) + ``object_weight`` * squared object distance (m^2): the BC
    loss's form with its own weights. The ``k`` nearest demonstration frames vote for the action
    with weights 1 / distance.
    """

    k: int = 5
    n_history: int = 3
    object_weight: float = 100.0

    def check_knn_settings(self) -> None:
        if self.k < 1:
            raise ValueError(f"k must be >= 1, got {self.k}")
        if self.n_history < 1:
            raise ValueError(f"n_history must be >= 1, got {self.n_history}")
        self.check_pose_weights(object_weight=self.object_weight)
