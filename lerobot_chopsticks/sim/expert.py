"""Scripted expert: a state-feedback grasping controller standing in for the paper's human expert.

``act(state)`` maps the 11-D state alone to the next 8-D target pose, so it can label any
state (DAgger-style), not just replay a plan. The phase is recomputed from the state at every
step, from the object's position in the chopsticks frame and the opening:

- approach: move above the grasp pose with the sticks open;
- descend:  lower the tips beside the object (after an optional human-like pause);
- close:    squeeze the object against the bottom stick;
- lift:     raise it while squeezing; the env declares success after 1 s in the air.

A dropped object sends the expert back to approach. Seeded style parameters (speed, heading,
pitch and roll of the sticks, approach height, pauses) vary demonstrations as human ones vary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_chopsticks import layout
from lerobot_chopsticks.layout import OPENING_RANGE, orientation_quat
from lerobot_chopsticks.objects import object_spec
from lerobot_chopsticks.sim.env import LIFT_HEIGHT
from lerobot_chopsticks.sim.scene import sticks

LOOKAHEAD = 0.05  # s: how far ahead of the measured pose the target is put
BOTTOM_GAP = 0.005  # m, between the object and the bottom stick before closing
TOP_GAP = 0.006  # m, between the object and the open top stick
SQUEEZE = 0.06  # rad: closing target below the contact angle, which sets the grip force
SETTLE_STEPS = 15  # steps of closing before lifting
# The style's random stream for seed s is default_rng([s, STYLE_STREAM]), not default_rng(s): the env
# draws the placement first from default_rng(s), so the same stream would make each style field a
# function of the placement (the speed of x, the heading offset of y). Stream 1 is the collector's DART
# noise (``data/collect.py``).
STYLE_STREAM = 2
_LIFT = np.array([0.0, 0.0, LIFT_HEIGHT + 0.03])  # lift target above the grasp pose
# The range of each continuous style field that ``Style.sample`` draws uniformly from.
STYLE_RANGES = {
    "speed": (0.06, 0.11),
    "yaw_offset": (-0.25, 0.25),
    "pitch": (0.55, 0.75),
    "roll": (0.05, 0.25),
    "approach_height": (0.03, 0.05),
}


@dataclass(frozen=True)
class Style:
    """How one demonstration is carried out; drawn per episode from the seed."""

    speed: float = 0.08  # m/s
    yaw_offset: float = 0.0  # rad, heading of the sticks relative to the direction base -> object
    pitch: float = 0.65  # rad, downward tilt of the sticks
    roll: float = 0.15  # rad, tilt of the opening plane
    approach_height: float = 0.04  # m above the grasp pose
    pause_steps: int = 0  # steps of stillness above the object before descending

    @classmethod
    def sample(cls, rng: np.random.Generator) -> Style:
        drawn = {name: rng.uniform(*bounds) for name, bounds in STYLE_RANGES.items()}  # in this order
        return cls(**drawn, pause_steps=int(rng.integers(0, 40)) if rng.random() < 0.5 else 0)


def _distance_to_segment(point: np.ndarray, start: np.ndarray, end: np.ndarray) -> float:
    along = end - start
    t = min(1.0, max(0.0, (point - start).dot(along) / max(along.dot(along), 1e-12)))
    return _norm(point - (start + t * along))


def _norm(vec: np.ndarray) -> float:
    """``np.linalg.norm(vec)`` (which is ``sqrt(vec.dot(vec))``) without its wrapper's overhead."""
    return math.sqrt(vec.dot(vec))


class ScriptedExpert:
    """Picks up ``task``'s object from any state; ``seed`` draws the style (None: the mean style)."""

    def __init__(self, task: str, seed: int | None = 0):
        self.object = object_spec(task)
        # Stick length (hinge to tip, for the opening-to-aperture conversion) and radius, as compiled.
        self._stick_length, self._stick_radius = sticks().length, sticks().radius
        self._offset, self._contact, self._opened = self._grasp_offsets()  # fixed by the object
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        self.style = Style() if seed is None else Style.sample(np.random.default_rng([seed, STYLE_STREAM]))
        self._above = np.array([0.0, 0.0, self.style.approach_height])
        self._paused = 0
        self._closing = 0  # steps spent closing, so that the squeeze settles before lifting
        self.phase = "approach"

    # Geometry of the grasp, in the chopsticks frame (x along the stick, y towards the top stick).
    def _grasp_offsets(self) -> tuple[np.ndarray, float, float]:
        r = self.object.half_size
        length, radius = self._stick_length, self._stick_radius
        back = 0.3 * r + 0.0015  # object centre this far behind the tips
        # Gaps of a few mm on both sides absorb the model error (a near-constant tip offset of
        # 2-6 mm that the expert cannot see); closing then pushes the object onto the bottom stick.
        lateral = r + radius + BOTTOM_GAP  # object centre this far beside the bottom stick's axis
        reach = length - back
        contact = 2 * (r + radius) / reach  # opening at which both sticks touch
        opened = (2 * (r + radius) + BOTTOM_GAP + TOP_GAP) / reach
        return np.array([-back, lateral, 0.0]), contact, opened

    def act(self, state: np.ndarray) -> np.ndarray:
        # Called at every env step: scalars are Python floats and norms ``_norm``, which compute
        # the same floats as the NumPy calls they replace (tests/test_sim_trajectories.py).
        state = np.asarray(state, dtype=np.float64)
        tip, quat, obj = state[layout.POS], state[layout.QUAT], state[layout.OBJECT]
        opening = float(state[layout.OPENING])
        s = self.style
        half_size = self.object.half_size
        length, radius = self._stick_length, self._stick_radius
        grasp_quat = orientation_quat(self.heading(obj), s.pitch, s.roll)
        contact, opened = self._contact, self._opened
        grasp = obj - _rotate(grasp_quat, self._offset)
        # Keep the tip clear of the plate, whose height the resting object tells.
        grasp[2] = max(grasp[2], obj[2] - half_size + radius + 0.0015)
        above = grasp + self._above

        # The object in the sticks' frame.
        rel_x, rel_y, rel_z = _rotate(_conjugate(quat), obj - tip).tolist()
        reach = length + rel_x
        between = (
            -0.035 < rel_x < 0.004
            and -0.002 < rel_y < reach * opening + 0.002
            and abs(rel_z) < half_size + 0.004
        )
        # At the grasp, or stopped just above it (by the plate, when the tip is lower than believed).
        at_grasp = _norm((tip - grasp)[:2]) < 0.003 and tip[2] - grasp[2] < 0.004
        off_path = _distance_to_segment(tip, above, grasp)

        # Squeezed: the opening has come down to the object's width where it lies along the sticks.
        squeezed = opening < 2 * (half_size + radius) / reach + 0.01
        if between and squeezed and (self.phase == "lift" or self._closing >= SETTLE_STEPS):
            self.phase = "lift"
            target, target_opening = grasp + _LIFT, contact - SQUEEZE
            target[:2] = tip[:2]
        elif between and (at_grasp or opening < opened - 0.02):
            self.phase = "close"
            self._closing += 1
            target, target_opening = grasp, contact - SQUEEZE
        elif _norm(tip - above) < 0.003 or (self.phase in ("descend", "close") and off_path < 0.006):
            self.phase = "descend"
            if self._paused < s.pause_steps:
                self._paused += 1
                return np.concatenate([tip, quat, [opening]])
            target, target_opening = grasp, opened
        else:
            self.phase = "approach"
            self._closing = 0
            target, target_opening = above, opened

        step = s.speed * LOOKAHEAD
        delta = target - tip
        dist = _norm(delta)
        action = np.empty(layout.ACTION_DIM)
        action[layout.POS] = target if dist <= step else tip + delta * (step / dist)
        action[layout.QUAT] = self._turn(quat, grasp_quat, 1.5 * LOOKAHEAD)
        action[layout.OPENING] = min(OPENING_RANGE[1], max(OPENING_RANGE[0], target_opening))  # np.clip
        return action

    def heading(self, obj: np.ndarray) -> float:
        """The sticks' yaw at the grasp (rad): the bearing of the object from the base, turned by the style."""
        return np.arctan2(obj[1], obj[0]) + self.style.yaw_offset

    @staticmethod
    def _turn(current: np.ndarray, target: np.ndarray, max_angle: float) -> np.ndarray:
        """Rotate from ``current`` towards ``target`` by at most ``max_angle`` (rad), the short way."""
        current = current / _norm(current)
        if current.dot(target) < 0:
            target = -target
        delta = np.empty(3)
        mujoco.mju_subQuat(delta, target, current)  # rotation vector taking current to target
        angle = _norm(delta)
        if angle <= max_angle:
            return layout.canonicalize_quat(target)
        quat = current.copy()
        mujoco.mju_quatIntegrate(quat, delta / angle, max_angle)
        return layout.canonicalize_quat(quat)


def _rotate(quat: np.ndarray, vec: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, np.asarray(vec, dtype=np.float64), quat / _norm(quat))
    return out


def _conjugate(quat: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_negQuat(out, np.asarray(quat, dtype=np.float64))
    return out
