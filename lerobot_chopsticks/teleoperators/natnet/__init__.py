from .config_natnet import NatNetTeleopConfig

__all__ = ["NatNetTeleopConfig"]
