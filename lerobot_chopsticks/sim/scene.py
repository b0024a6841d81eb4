"""The MuJoCo scene: the robot (assets/chopsticks_robot.xml), the plate, and one task object.

The plate's and the sticks' geometry and the physics step are read from the compiled model, so
the XML stays their only description; the objects are those of :mod:`lerobot_chopsticks.objects`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import mujoco
import numpy as np

from lerobot_chopsticks import layout
from lerobot_chopsticks.objects import object_spec

ASSETS = Path(__file__).parent / "assets"
ROBOT_XML = ASSETS / "chopsticks_robot.xml"
SCENE_XML = ASSETS / "scene.xml"

BOTTOM_STICK_GEOMS = ("bottom_rear", "bottom_front")
TOP_STICK_GEOMS = ("top_rear", "top_front")


def build_model(task: str) -> mujoco.MjModel:
    """Compile the scene with the task's object as a free body named "object".

    The object's geom takes its contact settings, type and colour from the scene's default
    class named after its shape ("box" or "sphere"); only its size and mass come from
    :mod:`lerobot_chopsticks.objects`.
    """
    spec_obj = object_spec(task)
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    body = spec.worldbody.add_body(name="object", pos=[0.48, 0.0, 0.05])
    body.add_freejoint(name="object_free")
    size = [spec_obj.half_size] * 3 if spec_obj.shape == "box" else [spec_obj.half_size, 0.0, 0.0]
    body.add_geom(default=spec.find_default(spec_obj.shape), name="object", mass=spec_obj.mass, size=size)
    return spec.compile()


@dataclass(frozen=True)
class Sticks:
    """The chopsticks as compiled: ``length`` from the top stick's hinge to the tip along the
    bottom stick, and ``radius`` of the front segments (m)."""

    length: float
    radius: float


@cache
def sticks() -> Sticks:
    """Stick geometry read from the compiled robot (assets/chopsticks_robot.xml), its only description."""
    return sticks_from_model(mujoco.MjModel.from_xml_path(str(ROBOT_XML)))


def sticks_from_model(model: mujoco.MjModel) -> Sticks:
    def geom_id(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)

    radii = {float(model.geom_size[geom_id(g), 0]) for g in (BOTTOM_STICK_GEOMS[1], TOP_STICK_GEOMS[1])}
    if len(radii) != 1:
        raise ValueError(f"the sticks' front segments differ in radius: {sorted(radii)}")
    tip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")
    hinge = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "top_stick")
    bottom = model.site_bodyid[tip]
    # The tip site's x in the bottom stick's frame, less the hinge's x offset from that frame
    # (both bodies hang from the same link; in the XML the hinge sits beside the stick's rear end).
    length = float(model.site_pos[tip, 0] - (model.body_pos[hinge, 0] - model.body_pos[bottom, 0]))
    return Sticks(length=length, radius=radii.pop())


def control_substeps(model: mujoco.MjModel, fps: float) -> int:
    """Physics steps per action at ``fps``: 1 / (fps x the MJCF's timestep), which must be a whole number."""
    substeps = round(1.0 / (fps * model.opt.timestep))
    if substeps < 1 or not math.isclose(substeps * model.opt.timestep * fps, 1.0, rel_tol=1e-9):
        raise ValueError(
            f"the control period 1/{fps} s is not a whole number of {model.opt.timestep} s physics steps"
        )
    return substeps


@dataclass(frozen=True)
class Plate:
    """The square workstation plate, as compiled: centre (x, y), half side and top height (m)."""

    center: np.ndarray
    half_side: float
    top: float

    GRID = layout.GRID  # the paper's 5 x 5 evaluation grid (lerobot_chopsticks.layout)

    @property
    def cell(self) -> float:
        return 2 * self.half_side / self.GRID

    def grid_xy(self, index: int) -> np.ndarray:
        """Centre of grid cell ``index mod 25``; row-major, rows along x (away from the robot)."""
        row, col = layout.grid_cell(index)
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
