"""Policy types; importing a ``configuration_*`` module registers its PreTrainedConfig."""
