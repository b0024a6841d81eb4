"""DAgger's labellers: the scripted expert run in shadow along a trajectory, and versions of it
without the history the state does not show."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from common.demos import Demos
from lerobot_chopsticks.layout import OBJECT, OPENING, POS, QUAT

DEPTH_TOLERANCE = 0.003  # m: the depth labeller lifts only with the tip this close above the grasp


# make_labeller's kinds
LABELLERS = ("shadow", "state", "settle", "ramp", "depth", "geometric", "matched", "styled")


def make_labeller(task: str, kind: str = "shadow", seed: int | None = None):
    """DAgger's labeller: the mean-style expert run in shadow (``shadow``: its phase and counters
    follow the trajectory), as a function of the state alone (``state``, ``ramp``), with only its
    closing count (``settle``, ``depth``, ``geometric``), in shadow with the style that the state's
    orientation shows (``matched``), or in shadow with the style drawn from ``seed`` (``styled``, as a
    demonstration of that seed's)."""
    from lerobot_chopsticks.layout import orientation_quat
    from lerobot_chopsticks.sim.expert import SETTLE_STEPS, STYLE_RANGES, ScriptedExpert, Style
    from lerobot_chopsticks.sim.expert import _rotate as rotate
    from lerobot_chopsticks.sim.scene import plate_of

    class StateLabeller(ScriptedExpert):
        """The mean-style expert without memory: every call starts from the same phase memory, so
        descend is 'near the descent path', lift is 'squeezed between the sticks' (no settling count)."""

        def act(self, state: np.ndarray) -> np.ndarray:
            self.phase, self._closing = "descend", SETTLE_STEPS
            return super().act(state)

    class SettleLabeller(ScriptedExpert):
        """As ``StateLabeller``, but keeping the one count the state cannot tell: the steps spent
        closing (reset on approach), so that the squeeze settles before the lift."""

        def act(self, state: np.ndarray) -> np.ndarray:
            self.phase = "descend"
            return super().act(state)

    class RampLabeller(StateLabeller):
        """As ``StateLabeller``, but squeezed sticks move at 20 % of the speed, rising to full speed
        over the object's first 3 mm above its rest: a slow start of the lift instead of a count."""

        def __init__(self, task: str, seed: int | None = None):
            super().__init__(task, seed)
            self.rest_z = plate_of(task).top + self.object.half_size  # once, not per step (builds the model)

        def act(self, state: np.ndarray) -> np.ndarray:
            lifted = max(0.0, float(state[OBJECT][2]) - self.rest_z)
            squeezed = state[OPENING] < self._contact + 0.015
            self.style = replace(
                Style(), speed=Style().speed * (min(1.0, 0.2 + lifted / 0.003) if squeezed else 1.0)
            )
            return super().act(state)

    class DepthLabeller(SettleLabeller):
        """As ``SettleLabeller``, but the closing count stops short of the lift while the tip is more
        than ``DEPTH_TOLERANCE`` above the grasp height: a squeeze above the grasp is labelled "keep closing
        and descend", not "lift" (the object held, the grasp height moves with it)."""

        def act(self, state: np.ndarray) -> np.ndarray:
            obj, s = state[OBJECT], self.style
            grasp_quat = orientation_quat(float(self.heading(obj)), s.pitch, s.roll)
            grasp_z = obj[2] - rotate(grasp_quat, self._offset)[2]
            grasp_z = max(grasp_z, obj[2] - self.object.half_size + self._stick_radius + 0.0015)
            if state[2] - grasp_z > DEPTH_TOLERANCE:
                self._closing = min(self._closing, SETTLE_STEPS - 1)
            return super().act(state)

    class GeometricLabeller(SettleLabeller):
        """As ``SettleLabeller``, but without the expert's opening-keyed close rule (close once the
        opening is 20 mrad below open): sticks that began to close away from the grasp, not yet
        squeezed, are labelled "open and descend" instead of "keep closing"."""

        def act(self, state: np.ndarray) -> np.ndarray:
            if self._contact + 0.01 < state[OPENING] < self._opened - 0.02:
                state = state.copy()
                state[OPENING] = self._opened - 0.02  # the rule's bound, which it does not pass
            return super().act(state)

    class MatchedLabeller(ScriptedExpert):
        """The shadow expert whose style's heading offset, pitch and roll are, at every call, those of
        the state's orientation clipped to the styles' ranges: it keeps an orientation a styled
        demonstrator could hold, as the demonstrations do, and turns back only from one outside them."""

        def act(self, state: np.ndarray) -> np.ndarray:
            yaw, pitch, roll = Rotation.from_quat(state[QUAT], scalar_first=True).as_euler("ZYX")
            offset = np.angle(np.exp(1j * (yaw - np.arctan2(state[OBJECT][1], state[OBJECT][0]))))
            self.style = replace(
                self.style,
                yaw_offset=float(np.clip(offset, *STYLE_RANGES["yaw_offset"])),
                pitch=float(np.clip(pitch, *STYLE_RANGES["pitch"])),
                roll=float(np.clip(roll, *STYLE_RANGES["roll"])),
            )
            return super().act(state)

    labellers = {
        "geometric": GeometricLabeller,
        "matched": MatchedLabeller,
        "shadow": ScriptedExpert,
        "state": StateLabeller,
        "settle": SettleLabeller,
        "ramp": RampLabeller,
        "depth": DepthLabeller,
    }
    if kind == "styled":
        return ScriptedExpert(task, seed=seed)
    return labellers[kind](task, seed=None)


def shadow_expert(demos: Demos, task: str, labeller: str = "shadow") -> tuple[np.ndarray, list[str]]:
    """DAgger's labeller (``make_labeller``, as in ``rollout``) along each demonstration: its label
    and its phase at every state (its counters run per episode)."""
    expert = make_labeller(task, labeller)
    labels, phases, last = np.empty_like(demos.actions), [], None
    for i, (state, episode) in enumerate(zip(demos.states, demos.episode, strict=True)):
        if episode != last:
            expert.reset(None)
            last = episode
        labels[i] = expert.act(state)
        phases.append(expert.phase)
    return labels, phases


def shadow_label_gaps(demos: Demos, task: str, episodes: int, labeller: str = "shadow") -> dict:
    """DAgger's labeller (the mean-style expert in shadow, as in ``rollout``) on the demonstrations'
    own states: how far its labels are from the recorded actions of the styled demonstrations."""
    from scipy.spatial.transform import Rotation

    keep = np.isin(demos.episode, np.unique(demos.episode)[:episodes])
    demos = Demos(demos.states[keep], demos.actions[keep], demos.episode[keep])
    labels, actions = shadow_expert(demos, task, labeller)[0], demos.actions
    gaps = {
        "position_mm": 1e3 * np.linalg.norm(labels[:, POS] - actions[:, POS], axis=1),
        "orientation_deg": np.degrees(
            (
                Rotation.from_quat(labels[:, QUAT], scalar_first=True).inv()
                * Rotation.from_quat(actions[:, QUAT], scalar_first=True)
            ).magnitude()
        ),
        "opening_mrad": 1e3 * np.abs(labels[:, OPENING] - actions[:, OPENING]),
    }
    summary = {k: {"median": float(np.median(v)), "p90": float(np.quantile(v, 0.9))} for k, v in gaps.items()}
    return {"episodes": episodes, "frames": len(labels), **summary}
