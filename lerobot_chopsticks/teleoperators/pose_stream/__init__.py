from .config_pose_stream import PoseStreamTeleopConfig

__all__ = ["PoseStreamTeleopConfig"]
