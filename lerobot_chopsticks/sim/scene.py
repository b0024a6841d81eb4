"""The MuJoCo scene: the robot (assets/chopsticks_robot.xml), the plate, and one task object.

The plate's geometry is read from the compiled model, so the XML stays its only description;
the objects are those of :mod:`lerobot_chopsticks.objects`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import mujoco
import numpy as np

from lerobot_chopsticks.objects import object_spec

ASSETS = Path(__file__).parent / "assets"
ROBOT_XML = ASSETS / "chopsticks_robot.xml"
SCENE_XML = ASSETS / "scene.xml"

ARM_JOINTS: tuple[str, ...] = (
    "base_yaw",
    "shoulder_pitch",
    "elbow_pitch",
    "wrist_pitch",
    "wrist_yaw",
    "wrist_roll",
)
OPENING_JOINT = "opening"
BOTTOM_STICK_GEOMS = ("bottom_rear", "bottom_front")
TOP_STICK_GEOMS = ("top_rear", "top_front")
STICK_RADIUS = 0.0025  # front segments of both sticks


def build_model(task: str) -> mujoco.MjModel:
    """Compile the scene with the task's object as a free body named "object"."""
    spec_obj = object_spec(task)
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    body = spec.worldbody.add_body(name="object", pos=[0.48, 0.0, 0.05])
    body.add_freejoint(name="object_free")
    geom = body.add_geom(name="object", mass=spec_obj.mass)
    if spec_obj.shape == "box":
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = [spec_obj.half_size] * 3
        geom.rgba = [0.85, 0.25, 0.2, 1.0]
    else:
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.size = [spec_obj.half_size, 0.0, 0.0]
        geom.rgba = [0.2, 0.45, 0.85, 1.0]
    # Plastic on bamboo/ceramic; condim 6 adds rolling friction so a ball does not roll away forever.
    geom.friction = [0.8, 0.02, 0.0005]
    geom.condim = 6 if spec_obj.shape == "sphere" else 4
    geom.contype = 1
    geom.conaffinity = 3
    geom.solref = [0.004, 1.0]
    geom.solimp = [0.95, 0.99, 0.001, 0.5, 2.0]
    return spec.compile()


@dataclass(frozen=True)
class Plate:
    """The square workstation plate, as compiled: centre (x, y), half side and top height (m)."""

    center: np.ndarray
    half_side: float
    top: float

    GRID = 5  # the paper's 5 x 5 evaluation grid

    @property
    def cell(self) -> float:
        return 2 * self.half_side / self.GRID

    def grid_xy(self, index: int) -> np.ndarray:
        """Centre of grid cell ``index mod 25``; row-major, rows along x (away from the robot)."""
        row, col = divmod(index % (self.GRID * self.GRID), self.GRID)
        offsets = (np.array([row, col]) - (self.GRID - 1) / 2) * self.cell
        return self.center + offsets

    def random_xy(self, rng: np.random.Generator, margin: float) -> np.ndarray:
        """A uniform position on the plate, ``margin`` (m) inside its edges."""
        half = self.half_side - margin
        return self.center + rng.uniform(-half, half, size=2)


@cache
def plate_of(task: str) -> Plate:
    return plate_from_model(build_model(task))


def plate_from_model(model: mujoco.MjModel) -> Plate:
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "plate")
    pos, size = model.geom_pos[gid], model.geom_size[gid]
    return Plate(center=pos[:2].copy(), half_side=float(size[0]), top=float(pos[2] + size[2]))
