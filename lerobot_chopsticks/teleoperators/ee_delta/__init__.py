from .config_ee_delta import ChopsticksGamepadTeleopConfig, ChopsticksKeyboardTeleopConfig

__all__ = ["ChopsticksGamepadTeleopConfig", "ChopsticksKeyboardTeleopConfig"]
