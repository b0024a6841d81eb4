"""``lerobot-chopsticks info``: show what this plugin registers in LeRobot's registries."""

from __future__ import annotations

from dataclasses import dataclass

OUR_MODULE_PREFIX = "lerobot_chopsticks."


def registered_types() -> dict[str, list[str]]:
    """Names that LeRobot's registries resolve to classes of this package, by registry."""
    from lerobot.configs import PreTrainedConfig
    from lerobot.envs import EnvConfig
    from lerobot.robots import RobotConfig
    from lerobot.teleoperators import TeleoperatorConfig
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    registries = {
        "policy": PreTrainedConfig,
        "env": EnvConfig,
        "robot": RobotConfig,
        "teleoperator": TeleoperatorConfig,
    }
    return {
        kind: sorted(
            name
            for name, cls in registry.get_known_choices().items()
            if cls.__module__.startswith(OUR_MODULE_PREFIX)
        )
        for kind, registry in registries.items()
    }


@dataclass
class InfoConfig:
    """No options."""


def run(cfg: InfoConfig) -> int:
    del cfg
    for kind, names in registered_types().items():
        print(f"{kind:>12}: {', '.join(names) or '(none)'}")
    return 0
