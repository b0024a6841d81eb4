"""The paper's three objects and their dataset task strings (no MuJoCo import: data tools use it)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ObjectSpec:
    """A task object: ``half_size`` is the cube's half edge or the ball's radius (m)."""

    name: str
    shape: str  # "box" or "sphere"
    half_size: float
    mass: float  # kg
    task: str  # the dataset's task string

    @property
    def width(self) -> float:
        """Extent across the grasp (m): the cube's edge or the ball's diameter."""
        return 2 * self.half_size


OBJECTS: dict[str, ObjectSpec] = {
    "cube": ObjectSpec(
        "cube", "box", 0.005, 0.0012, "pick up the 10 mm cube with the chopsticks and hold it"
    ),
    "ball20": ObjectSpec(
        "ball20", "sphere", 0.010, 0.004, "pick up the 20 mm ball with the chopsticks and hold it"
    ),
    "ball14": ObjectSpec(
        "ball14", "sphere", 0.007, 0.003, "pick up the 14 mm ball with the chopsticks and hold it"
    ),
}


def object_spec(task: str) -> ObjectSpec:
    """The spec of ``task``; a clear error for an unknown name."""
    try:
        return OBJECTS[task]
    except KeyError:
        raise ValueError(f"unknown task {task!r}; expected one of {sorted(OBJECTS)}") from None
