"""Recorded trajectories: the env and the expert give what they gave when recorded.

Speed work on ``ChopsticksEnv.step``, the IK and ``ScriptedExpert.act`` (issue #15) must not
change behaviour. ``tests/data/sim_trajectories.npz`` holds expert episodes on each task (model
error on and off, grid and random placements, seeded and mean styles), a run of random,
partly out-of-workspace actions (the clamp, IK at its iteration cap and the joint limits) and
cold IK solves. On the machine that recorded them the replay is bit for bit; on another CPU,
NumPy's OpenBLAS picks other kernels and the last bits differ (measured on an AMD EPYC against
the Intel Xeon recording: expert episodes within 7e-11, the same flags, rewards and hold times).
So the test asks for exact flags, rewards and hold times and states, actions and IK residuals
within ``ATOL`` (issue #15's bound). IK at its iteration cap on unreachable targets amplifies such
differences and then turns them into other local solutions: the random-action run is compared
over its first ``RANDOM_STEPS_COMPARED`` steps within ``RANDOM_ATOL``, the cold solves where they
converged.

To check that a change is bit-identical, record on the same machine before it and compare after
(``np.array_equal``); regenerate the file only for an intended change of behaviour:

    MUJOCO_GL=egl PYTHONPATH=. .venv/bin/python tests/test_sim_trajectories.py [OUT.npz]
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
    "cube_grid_error": ({"task": "cube", "placement": "grid"}, 7, 8),
    "cube_random_error_seed3": ({"task": "cube", "model_error_seed": 3}, 11, None),
    "ball20_grid_exact": ({"task": "ball20", "placement": "grid", "model_error": 0.0}, 18, 10),
    "ball14_grid_error": ({"task": "ball14", "placement": "grid"}, 2, 9),
    # Fails (drops and retries) within MAX_STEPS: the regrasp path.
    "ball14_grid_error_seed5": ({"task": "ball14", "placement": "grid", "model_error_seed": 5}, 2, 9),
    "ball14_random_noiseless": ({"task": "ball14", "actuation_noise": 0.0}, 23, None),
    "cube_random_actions": ({"task": "cube"}, 5, "random"),
}
FIELDS = ("states", "actions", "rewards", "flags", "ik_residual", "held_time")
EXACT_FIELDS = ("rewards", "flags", "held_time")
ATOL = 1e-9
RANDOM_STEPS_COMPARED = 40  # the AMD replay of the random run leaves the recording at step 44
RANDOM_ATOL = 1e-6  # and is 2.3e-8 off before it
IK_TOLERANCE = 1e-5  # Kinematics.solve_ik's default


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
def test_episode_matches_the_recording(reference, name):
    found = run_case(*CASES[name])
    random = CASES[name][2] == "random"
    steps, atol = (RANDOM_STEPS_COMPARED, RANDOM_ATOL) if random else (None, ATOL)
    for field in FIELDS:
        expected = reference[f"{name}/{field}"]
        assert found[field].shape == expected.shape, (field, found[field].shape, expected.shape)
        if field in EXACT_FIELDS:
            assert np.array_equal(found[field], expected), field
        else:
            np.testing.assert_allclose(
                found[field][:steps], expected[:steps], rtol=0, atol=atol, err_msg=field
            )


def test_expert_episodes_in_the_recording_succeed(reference):
    """The recording covers the whole task: grasp, lift and the 1 s hold."""
    for name, (_, _, style) in CASES.items():
        if style != "random" and name != "ball14_grid_error_seed5":
            assert reference[f"{name}/flags"][-1, 4], name


def test_cold_ik_matches_the_recording(reference):
    found = cold_ik()
    converged = reference["cold_ik/residual"] <= IK_TOLERANCE
    assert 5 <= converged.sum() <= 25  # the recording has both kinds
    np.testing.assert_array_equal(found["residual"] <= IK_TOLERANCE, converged)
    np.testing.assert_allclose(found["q"][converged], reference["cold_ik/q"][converged], rtol=0, atol=ATOL)


if __name__ == "__main__":
    import sys

    out = Path(sys.argv[1]) if len(sys.argv) > 1 else DATA
    out.parent.mkdir(exist_ok=True)
    arrays = record()
    np.savez_compressed(out, **arrays)
    for name in CASES:
        print(name, len(arrays[f"{name}/actions"]), "steps, success:", bool(arrays[f"{name}/flags"][-1, 4]))
    print("wrote", out, out.stat().st_size, "bytes")
