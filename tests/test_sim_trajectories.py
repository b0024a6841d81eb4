"""Recorded trajectories: the env and the expert give, bit for bit, what they gave when recorded.

Speed work on ``ChopsticksEnv.step``, the IK and ``ScriptedExpert.act`` (issue #15) must not
change behaviour. ``tests/data/sim_trajectories.npz`` holds expert episodes on each task (model
error on and off, grid and random placements, seeded and mean styles), a run of random,
partly out-of-workspace actions (the clamp, IK at its iteration cap and the joint limits) and
cold IK solves; the test replays them and asks for exact equality (``np.array_equal``, not a
tolerance). Regenerate only for an intended change of behaviour:

    MUJOCO_GL=egl PYTHONPATH=. .venv/bin/python tests/test_sim_trajectories.py
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path

import numpy as np
import pytest

from lerobot_chopsticks.sim.env import ChopsticksEnv, orientation_quat
from lerobot_chopsticks.sim.expert import ScriptedExpert
from lerobot_chopsticks.sim.kinematics import Kinematics

DATA = Path(__file__).parent / "data" / "sim_trajectories.npz"
MAX_STEPS = 600

# name: env kwargs, reset seed, expert style seed ("mean" = the mean style, "random" = random actions)
CASES = {
    "cube_grid_error": ({"task": "cube", "placement": "grid"}, 7, 7),
    "cube_random_error_seed3": ({"task": "cube", "model_error_seed": 3}, 11, None),
    "ball20_grid_exact": ({"task": "ball20", "placement": "grid", "model_error": 0.0}, 18, 4),
    "ball14_grid_error": ({"task": "ball14", "placement": "grid"}, 2, 9),
    # Fails (drops and retries) within MAX_STEPS: the regrasp path.
    "ball14_grid_error_seed5": ({"task": "ball14", "placement": "grid", "model_error_seed": 5}, 2, 9),
    "ball14_random_noiseless": ({"task": "ball14", "actuation_noise": 0.0}, 23, None),
    "cube_random_actions": ({"task": "cube"}, 5, "random"),
}
FIELDS = ("states", "actions", "rewards", "flags", "ik_residual", "held_time")


def run_case(env_kwargs: dict, seed: int, style) -> dict[str, np.ndarray]:
    env = ChopsticksEnv(**env_kwargs)
    obs, _ = env.reset(seed=seed)
    if style == "random":
        rng = np.random.default_rng(seed)
        low, high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)
        span = high - low
        policy = lambda state: rng.uniform(low - 0.1 * span, high + 0.1 * span)  # noqa: E731
        steps = 120
    else:
        policy = ScriptedExpert(env.task, seed=style).act
        steps = MAX_STEPS
    out = {name: [] for name in FIELDS}
    out["states"].append(obs["agent_pos"])
    for _ in range(steps):
        action = policy(obs["agent_pos"])
        obs, reward, terminated, truncated, info = env.step(action)
        out["states"].append(obs["agent_pos"])
        out["actions"].append(action)
        out["rewards"].append(reward)
        out["flags"].append(
            [terminated, truncated, info["clamped"], info["physics_error"], info["is_success"]]
        )
        out["ik_residual"].append(info["ik_residual"])
        out["held_time"].append(info["held_time"])
        if terminated or truncated:
            break
    return {name: np.asarray(values) for name, values in out.items()}


def cold_ik() -> dict[str, np.ndarray]:
    """IK from fixed starts to 30 seeded targets (some unreachable), at most 100 iterations."""
    kin = Kinematics(model_error=1.0, seed=2)
    rng = np.random.default_rng(0)
    qs, residuals = [], []
    start = np.array([0.0, -1.4, 2.2, 0.0, 0.0, 0.3])
    for _ in range(30):
        position = rng.uniform([0.2, -0.35, -0.05], [0.8, 0.35, 0.45])
        quat = orientation_quat(*rng.uniform([-1.0, 0.3, -0.4], [1.0, 1.0, 0.4]))
        q, residual = kin.solve_ik(position, quat, start + rng.normal(0.0, 0.3, 6), max_iters=100)
        qs.append(q)
        residuals.append(residual)
    return {"q": np.array(qs), "residual": np.array(residuals)}


def record() -> dict[str, np.ndarray]:
    arrays = {}
    for name, case in CASES.items():
        for field, value in run_case(*case).items():
            arrays[f"{name}/{field}"] = value
    for field, value in cold_ik().items():
        arrays[f"cold_ik/{field}"] = value
    return arrays


@pytest.fixture(scope="module")
def reference():
    with np.load(DATA) as data:
        return dict(data)


@pytest.mark.parametrize("name", list(CASES))
def test_episode_is_bit_identical_to_the_recording(reference, name):
    found = run_case(*CASES[name])
    for field in FIELDS:
        expected = reference[f"{name}/{field}"]
        assert found[field].shape == expected.shape, (field, found[field].shape, expected.shape)
        assert np.array_equal(found[field], expected), (field, np.abs(found[field] - expected).max())


def test_expert_episodes_in_the_recording_succeed(reference):
    """The recording covers the whole task: grasp, lift and the 1 s hold."""
    for name, (_, _, style) in CASES.items():
        if style != "random" and name != "ball14_grid_error_seed5":
            assert reference[f"{name}/flags"][-1, 4], name


def test_cold_ik_is_bit_identical_to_the_recording(reference):
    found = cold_ik()
    for field, value in found.items():
        assert np.array_equal(value, reference[f"cold_ik/{field}"]), field


if __name__ == "__main__":
    DATA.parent.mkdir(exist_ok=True)
    arrays = record()
    np.savez_compressed(DATA, **arrays)
    for name in CASES:
        print(name, len(arrays[f"{name}/actions"]), "steps, success:", bool(arrays[f"{name}/flags"][-1, 4]))
    print("wrote", DATA, DATA.stat().st_size, "bytes")
