"""Rollouts on validation placements (uniform random, seeds from ``VALIDATION_START_SEED``; never
the Table I grid), the expert handing over to a policy, open-loop errors, and the JSON report."""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from common.bc_trainer import PhaseBC
from common.demos import PHASES, from_frame, to_frame
from common.labellers import make_labeller
from lerobot_chopsticks.layout import OBJECT, OPENING, POS, QUAT
from lerobot_chopsticks.reproduce.report import wilson
from lerobot_chopsticks.seeds import VALIDATION_START_SEED


@dataclass
class Episode:
    seed: int
    success: bool
    steps: int
    states: np.ndarray = field(repr=False)
    labels: np.ndarray = field(repr=False)  # the shadow expert's actions at the visited states
    phases: list[str] = field(repr=False)


def rollout(
    env, policy, task: str, seed: int, beta: float = 0.0, rng=None, labeller: str = "shadow"
) -> Episode:
    """One episode of ``policy`` (or, with probability ``beta`` per step, the expert; ``policy=None``:
    the labeller drives) with DAgger's labeller (``make_labeller``, styled by ``seed``) labelling
    every visited state."""
    expert = make_labeller(task, labeller, seed)
    if hasattr(policy, "reset"):  # a policy with memory
        policy.reset()
    obs, _ = env.reset(seed=seed)
    states, labels, phases = [], [], []
    done, info, n = False, {}, 0
    while not done:
        state = obs["agent_pos"]
        label = expert.act(state)
        action = label if policy is None or (beta > 0 and rng.random() < beta) else policy(state)[0]
        states.append(state)
        labels.append(label)
        phases.append(expert.phase)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        n += 1
    return Episode(seed, bool(info["is_success"]), n, np.array(states), np.array(labels), phases)


def evaluate(
    policy,
    task: str,
    episodes: int,
    start_seed: int = VALIDATION_START_SEED,
    labeller: str = "shadow",
    object_y: tuple[float, float] | None = None,
    **env_kw,
) -> list[Episode]:
    """``episodes`` rollouts on the random placements of seeds ``start_seed``, ``start_seed + 1``, ...;
    with ``object_y`` = (low, high), on the first of those seeds whose object lies in that band of y."""
    from lerobot_chopsticks.sim.env import ChopsticksEnv

    env = ChopsticksEnv(task, placement="random", **env_kw)
    seeds = itertools.count(start_seed)
    if object_y is not None:
        seeds = (
            s for s in seeds if object_y[0] <= env.reset(seed=s)[0]["agent_pos"][OBJECT][1] <= object_y[1]
        )
    out = [rollout(env, policy, task, s, labeller=labeller) for s in itertools.islice(seeds, episodes)]
    env.close()
    return out


def summarise(episodes: list[Episode]) -> dict:
    return summarise_bools([e.success for e in episodes])


def summarise_bools(successes: list[bool]) -> dict:
    k, n = sum(successes), len(successes)
    return {"success": f"{k}/{n}", "rate": 100.0 * k / n, "ci95": wilson(k, n)}


def privileged_rollout(env, net: PhaseBC, frame: str, task: str, seed: int) -> Episode:
    """An episode of the privileged agent, the mean-style expert in shadow telling it the phase."""
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    expert = ScriptedExpert(task, seed=None)
    obs, _ = env.reset(seed=seed)
    states, labels, phases = [], [], []
    done, info = False, {}
    while not done:
        state = obs["agent_pos"]
        labels.append(expert.act(state))
        states.append(state)
        phases.append(expert.phase)
        with torch.no_grad():
            s, _ = to_frame(state[None], None, frame)
            out = from_frame(net(s, torch.tensor([PHASES.index(expert.phase)])), state[None], frame)
        obs, _, terminated, truncated, info = env.step(out.numpy()[0].astype(np.float64))
        done = terminated or truncated
    return Episode(seed, bool(info["is_success"]), len(states), np.array(states), np.array(labels), phases)


TAKEOVER_POINTS = ("start", "approach+50", "descend", "close", "lift+5", "expert")


def takeover(env, policy, task: str, seed: int, when: str, trace: list | None = None) -> bool:
    """The mean-style expert drives until ``when`` (its phase entered, or N steps into it), the
    policy from there on; ``start`` is the policy alone, ``expert`` the expert alone. ``trace``
    gets one row per policy step: tip above the object (mm), state / commanded / expert opening
    (mrad), the expert's phase."""
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    expert = ScriptedExpert(task, seed=None)
    obs, _ = env.reset(seed=seed)
    phase, _, after = when.partition("+")
    wait = int(after or 0)
    expert_drives, steps_in_phase = when != "start", 0
    while True:
        state = obs["agent_pos"]
        label = expert.act(state)
        if expert_drives and when != "expert" and expert.phase == phase:
            steps_in_phase += 1
            expert_drives = steps_in_phase <= wait
        action = label if expert_drives else policy(state)[0]
        if trace is not None and not expert_drives:
            trace.append(
                {
                    "tip_above_object_mm": round(1000 * float(state[2] - state[OBJECT][2]), 1),
                    "opening_mrad": round(1000 * float(state[OPENING]), 1),
                    "commanded_mrad": round(1000 * float(action[OPENING]), 1),
                    "expert_mrad": round(1000 * float(label[OPENING]), 1),
                    "expert_phase": expert.phase,
                }
            )
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return bool(info["is_success"])


def open_loop_errors(policy, states, actions, phases) -> dict:
    pred = policy(states)
    err_pos = 1000 * np.linalg.norm(pred[:, POS] - actions[:, POS], axis=1)
    step = 1000 * np.linalg.norm(actions[:, POS] - states[:, POS], axis=1)
    dot = np.abs((pred[:, QUAT] * actions[:, QUAT]).sum(1)).clip(max=1)
    err_rot = np.degrees(2 * np.arccos(dot))
    err_open = 1000 * (pred[:, OPENING] - actions[:, OPENING])
    out = {}
    phases = np.array(phases)
    for ph in ("approach", "descend", "close", "lift", "all"):
        m = np.ones(len(phases), bool) if ph == "all" else phases == ph
        if not m.any():
            continue
        out[ph] = {
            "frames": int(m.sum()),
            "pos_err_mm_median": round(float(np.median(err_pos[m])), 2),
            "cmd_step_mm_median": round(float(np.median(step[m])), 2),
            "rot_err_deg_median": round(float(np.median(err_rot[m])), 2),
            "opening_err_mrad_median": round(float(np.median(err_open[m])), 1),
            "opening_abs_err_mrad_p90": round(float(np.percentile(np.abs(err_open[m]), 90)), 1),
        }
    return out


def report(result: dict, out: Path | None) -> None:
    """Print the result as JSON and, given ``out``, write it there."""
    text = json.dumps(result, indent=1)
    print(text)
    if out:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
