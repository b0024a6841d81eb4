"""Test-wide settings: offscreen rendering and no Hub access."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco
os.environ.setdefault("HF_HUB_OFFLINE", "1")
