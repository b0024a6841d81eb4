"""The paper's three objects, their dataset task strings and Table I labels (no MuJoCo import: data
tools use it)."""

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
    label: str  # its column in Table I

    @property
    def width(self) -> float:
        """Extent across the grasp (m): the cube's edge or the ball's diameter."""
        return 2 * self.half_size


OBJECTS: dict[str, ObjectSpec] = {
    "cube": ObjectSpec(
        "cube",
        "box",
        half_size=0.005,
        mass=0.0012,
        task="pick up the 10 mm cube with the chopsticks and hold it",
        label="Cube",
    ),
    "ball20": ObjectSpec(
        "ball20",
        "sphere",
        half_size=0.010,
        mass=0.004,
        task="pick up the 20 mm ball with the chopsticks and hold it",
        label="Ball ⌀20 mm",
    ),
    "ball14": ObjectSpec(
        "ball14",
        "sphere",
        half_size=0.007,
        mass=0.003,
        task="pick up the 14 mm ball with the chopsticks and hold it",
        label="Ball ⌀14 mm",
    ),
}


def object_spec(task: str) -> ObjectSpec:
    """The spec of ``task``; a clear error for an unknown name."""
    try:
        return OBJECTS[task]
    except KeyError:
        raise ValueError(f"unknown task {task!r}; expected one of {sorted(OBJECTS)}") from None


def object_of_task(task: str) -> str:
    """The name of the object whose dataset task string is ``task``."""
    for name, spec in OBJECTS.items():
        if spec.task == task:
            return name
    raise ValueError(f"unknown task description {task!r}; known: {[s.task for s in OBJECTS.values()]}")
