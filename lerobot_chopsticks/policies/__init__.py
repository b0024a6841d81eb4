"""Policy types; importing a ``configuration_*`` module registers its PreTrainedConfig."""

from lerobot_chopsticks.policies.bc_knn_ensemble import configuration_bc_knn_ensemble  # noqa: F401
from lerobot_chopsticks.policies.chopsticks_expert import configuration_chopsticks_expert  # noqa: F401
from lerobot_chopsticks.policies.knn import configuration_knn  # noqa: F401
from lerobot_chopsticks.policies.noise_bc import configuration_noise_bc  # noqa: F401
