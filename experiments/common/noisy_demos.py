"""Demonstrations whose executed command carries correlated noise (DART's labels and a noisy
operator's), by the scripted expert or versions of its style."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np

from lerobot_chopsticks.layout import OPENING


class OUNoise:
    """Temporally correlated noise on the executed pose command (position m, opening rad)."""

    def __init__(self, rng, pos_std: float, open_std: float, rho: float):
        self.rng, self.rho = rng, rho
        self.std = np.array([pos_std] * 3 + [0.0] * 4 + [open_std])
        self.n = np.zeros(8)

    def reset(self) -> None:
        self.n = self.rng.normal(0.0, 1.0, 8) * self.std

    def __call__(self) -> np.ndarray:
        self.n = self.rho * self.n + np.sqrt(1 - self.rho**2) * self.rng.normal(0.0, 1.0, 8) * self.std
        return self.n


def face_aligned_expert(task: str):
    """The scripted expert with the sticks' heading taken from the cube's faces (world x: the
    cube rests axis-aligned) instead of the object's bearing from the base, turned by the style."""
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    class FaceAlignedExpert(ScriptedExpert):
        def heading(self, obj: np.ndarray) -> float:
            return self.style.yaw_offset

    return FaceAlignedExpert(task)


def scaled_style_expert(task: str, scale: float, face_aligned: bool = False):
    """The scripted expert (or :func:`face_aligned_expert`) whose per-episode style is the mean
    style plus ``scale`` times the drawn style's offset from it: 0 demonstrates one style, 1 the
    collector's spread."""
    from lerobot_chopsticks.sim.expert import ScriptedExpert, Style

    base = type(face_aligned_expert(task)) if face_aligned else ScriptedExpert

    class ScaledStyleExpert(base):
        def reset(self, seed: int | None = None) -> None:
            super().reset(seed)
            mean, drawn = asdict(Style()), asdict(self.style)
            scaled = {k: mean[k] + scale * (drawn[k] - mean[k]) for k in mean}
            scaled["pause_steps"] = round(scaled["pause_steps"])
            self.style = Style(**scaled)
            self._above = np.array([0.0, 0.0, self.style.approach_height])

    return ScaledStyleExpert(task)


def noisy_demos(
    task: str,
    episodes: int,
    pos_std: float,
    open_std: float,
    rho: float,
    out: Path,
    face_aligned: bool = False,
    style_scale: float = 1.0,
):
    """Expert demonstrations (seeded styles, random placements, seeds 0..) whose executed command
    carries OU noise. Two files from the same rollouts: ``out`` labels the states with the clean
    expert action (DART), ``out`` with ``_executed`` added with the executed one (a noisy human
    operator's recorded command). Failed episodes are dropped, as the collector drops them.
    ``face_aligned``: :func:`face_aligned_expert` demonstrates; ``style_scale``: see
    :func:`scaled_style_expert`."""
    from tqdm import tqdm

    from lerobot_chopsticks.sim.env import ChopsticksEnv
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    env = ChopsticksEnv(task, placement="random")
    if style_scale == 1.0:
        expert = face_aligned_expert(task) if face_aligned else ScriptedExpert(task)
    else:
        expert = scaled_style_expert(task, style_scale, face_aligned)
    noise = OUNoise(np.random.default_rng(12345), pos_std, open_std, rho)
    S, A, X, E = [], [], [], []
    seed, kept = 0, 0
    bar = tqdm(total=episodes, desc="noisy demos")
    while kept < episodes:
        obs, _ = env.reset(seed=seed)
        expert.reset(seed)
        noise.reset()
        states, labels, executions = [], [], []
        while True:
            state = obs["agent_pos"]
            clean = expert.act(state)
            executed = clean + noise()
            executed[OPENING] = np.clip(executed[OPENING], 0.0, 0.4)
            states.append(state)
            labels.append(clean)
            executions.append(executed)
            obs, _, terminated, truncated, info = env.step(executed)
            if terminated or truncated:
                break
        seed += 1
        if info["is_success"]:
            S.append(np.array(states))
            A.append(np.array(labels))
            X.append(np.array(executions))
            E.append(np.full(len(states), kept))
            kept += 1
            bar.update(1)
    bar.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, states=np.concatenate(S), actions=np.concatenate(A), episode=np.concatenate(E))
    executed_out = out.with_name(out.stem + "_executed.npz")
    np.savez(executed_out, states=np.concatenate(S), actions=np.concatenate(X), episode=np.concatenate(E))
    return {"kept": kept, "simulated": seed}
