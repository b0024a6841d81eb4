import json
import math

import numpy as np
import pytest
import torch
from scipy import stats

from lerobot_chopsticks.noise_gym import run_noise_experiment
from lerobot_chopsticks.noise_gym.bc import noise_sigma_hat, train_bc
from lerobot_chopsticks.noise_gym.cs285 import REFERENCE_DIR, ExpertPolicy, load_expert_data
from lerobot_chopsticks.noise_gym.experts import linearize_env_step
from lerobot_chopsticks.noise_gym.rollout import rollout
from lerobot_chopsticks.noise_gym.tasks import get_task


def make_expert(name):
    return get_task(name, REFERENCE_DIR).make_expert()


def test_linearisation_predicts_a_small_env_step():
    import gymnasium as gym

    A, B = linearize_env_step("InvertedPendulum-v5")
    env = gym.make("InvertedPendulum-v5").unwrapped
    env.reset(seed=0)

    def step(x, u):
        env.set_state(x[:2], x[2:])
        return env.step(u)[0]

    # the pole's geometry leans by 1 mm, so the upright pose drifts: compare against that drift
    x0, u = np.array([0.01, -0.02, 0.03, 0.01]), np.array([0.1])
    drift = step(np.zeros(4), np.zeros(1))
    assert np.allclose(step(x0, u) - drift, A @ x0 + B @ u, atol=2e-4)


@pytest.mark.parametrize(
    ("task", "good_enough"),
    [("InvertedPendulum-v5", 1000.0), ("InvertedDoublePendulum-v5", 9300.0), ("Reacher-v5", -6.0)],
)
def test_experts_solve_their_tasks(task, good_enough):
    result = rollout(task, make_expert(task), seeds=range(3))
    assert result.returns.min() >= good_enough


def test_get_task_rejects_unknown_task():
    with pytest.raises(ValueError, match="no expert for 'Pusher-v5'"):
        get_task("Pusher-v5", REFERENCE_DIR)


def test_get_task_names_the_missing_reference_file(tmp_path):
    with pytest.raises(
        FileNotFoundError, match=rf"^{tmp_path}/expert_policy_Hopper.npz: no such file; Hopper-v5"
    ):
        get_task("Hopper-v5", tmp_path)
    assert get_task("Reacher-v5", tmp_path).data is None  # the analytic experts read no files


def test_rollout_records_each_observation_once_in_order():
    import gymnasium as gym

    result = rollout("Reacher-v5", make_expert("Reacher-v5"), seeds=[3, 4], record=True)
    assert result.lengths.tolist() == [50, 50]
    assert result.states.shape == (100, 10) and result.actions.shape == (100, 2)
    first, _ = gym.make("Reacher-v5").reset(seed=3)
    assert np.array_equal(result.states[0], first)
    # consecutive recorded states differ (no aliasing of a reused observation buffer)
    assert np.all(np.abs(np.diff(result.states[:50], axis=0)).sum(axis=1) > 0)


def _linear_data(n=512, seed=0):
    rng = np.random.default_rng(seed)
    states = rng.normal(size=(n, 3)) * [1.0, 10.0, 0.1]
    actions = states @ np.array([[0.5], [0.02], [3.0]])
    return states, actions


def test_train_bc_fits_and_pairs_agents_by_seed():
    states, actions = _linear_data()
    agent = train_bc(states, actions, seed=0, eta=0.0, steps=1500)
    assert np.mean((agent(states) - actions) ** 2) < 0.01 * actions.var()
    # same seed: same initial weights whatever eta; training with noise then changes them
    init_plain, init_noisy = (train_bc(states, actions, seed=1, eta=e, steps=0) for e in (0.0, 1.0))
    for p, q in zip(init_plain.net.parameters(), init_noisy.net.parameters(), strict=True):
        assert torch.equal(p, q)
    plain, noisy = (train_bc(states, actions, seed=1, eta=e, steps=20) for e in (0.0, 1.0))
    again = train_bc(states, actions, seed=1, eta=0.0, steps=20)
    assert np.array_equal(plain(states), again(states))
    assert not np.allclose(plain(states), noisy(states))


def _write_tiny_reference(folder, obs_dim=11, act_dim=3, steps=(30, 20), seed=0):
    """CS285-layout files, tiny: Hopper data and policy (its dimensions), a Humanoid policy."""
    rng = np.random.default_rng(seed)
    data = {}
    for i, n in enumerate(steps):
        data[f"path{i}_observation"] = rng.normal(size=(n, obs_dim)).astype(np.float32)
        data[f"path{i}_action"] = rng.normal(size=(n, act_dim)).astype(np.float32)
        data[f"path{i}_reward"] = np.full(n, i + 1.0, dtype=np.float32)
        data[f"path{i}_next_observation"] = data[f"path{i}_observation"]
        data[f"path{i}_terminal"] = np.zeros(n, dtype=np.float32)
    np.savez(folder / "expert_data_Hopper-v2.npz", **data)
    policy = _tiny_policy(rng, obs_dim, act_dim)
    np.savez(folder / "expert_policy_Hopper.npz", **policy)
    np.savez(folder / "expert_policy_Humanoid.npz", **_tiny_policy(rng, 376, 17))
    return data, policy


def _tiny_policy(rng, obs_dim, act_dim):
    mean = rng.normal(size=(1, obs_dim))
    return {
        "obsnorm_mean": mean,
        "obsnorm_meansq": mean**2 + 4.0,  # std 2
        "hidden0_W": rng.normal(size=(obs_dim, 5)),
        "hidden0_b": rng.normal(size=(1, 5)),
        "out_W": rng.normal(size=(5, act_dim)),
        "out_b": rng.normal(size=(1, act_dim)),
        "logstdevs": np.zeros((1, act_dim)),
        "nonlin": np.array("tanh"),
    }


def test_load_expert_data_concatenates_paths_in_order(tmp_path):
    data, _ = _write_tiny_reference(tmp_path)
    loaded = load_expert_data(tmp_path / "expert_data_Hopper-v2.npz")
    assert loaded.states.shape == (50, 11) and loaded.actions.shape == (50, 3)
    assert loaded.states.dtype == np.float64
    assert np.array_equal(loaded.states[30:], data["path1_observation"])
    assert np.array_equal(loaded.actions[:30], data["path0_action"])
    assert loaded.returns.tolist() == [30.0, 40.0]
    del data["path1_reward"]
    np.savez(tmp_path / "broken.npz", **data)
    with pytest.raises(KeyError, match=r"broken\.npz: no key 'path1_reward'"):
        load_expert_data(tmp_path / "broken.npz")


def test_expert_policy_is_the_normalised_tanh_mlp(tmp_path):
    _, p = _write_tiny_reference(tmp_path)
    expert = ExpertPolicy(tmp_path / "expert_policy_Hopper.npz")
    obs = np.random.default_rng(1).normal(size=(4, 11))
    h = np.tanh((obs - p["obsnorm_mean"]) / (2.0 + 1e-6) @ p["hidden0_W"] + p["hidden0_b"])
    assert np.allclose(expert(obs), h @ p["out_W"] + p["out_b"])
    np.savez(tmp_path / "relu.npz", **{**p, "nonlin": np.array("relu")})
    with pytest.raises(ValueError, match=r"relu\.npz: key 'nonlin' is 'relu'"):
        ExpertPolicy(tmp_path / "relu.npz")


@pytest.mark.parametrize("env", ["Ant", "HalfCheetah", "Hopper", "Walker2d"])
def test_reference_experts_reproduce_their_data(env):
    # the real files (CI has ../shared/ beside the clone): the policy's mean action is the label
    data = load_expert_data(REFERENCE_DIR / f"expert_data_{env}-v2.npz")
    expert = ExpertPolicy(REFERENCE_DIR / f"expert_policy_{env}.npz")
    assert data.states.shape[0] == 2000 and data.returns.min() > 3700
    assert np.allclose(expert(data.states), data.actions, atol=1e-4)


@pytest.mark.parametrize("name", ["Ant-v4", "Hopper-v5"])
def test_reference_expert_still_performs_in_gymnasium(name):
    task = get_task(name, REFERENCE_DIR)
    result = rollout(task.env_id, task.make_expert(), seeds=[0], env_kwargs=task.env_kwargs)
    assert result.lengths.tolist() == [1000] and result.returns.min() > 3500


def test_noise_sigma_hat_definitions():
    x = torch.tensor([[0.0, 0.0], [2.0, 4.0]])
    assert torch.allclose(noise_sigma_hat(x, "std"), torch.tensor([2.0, 8.0]).sqrt())  # ddof = 1
    assert torch.allclose(noise_sigma_hat(x, "var"), torch.tensor([2.0, 8.0]))
    assert torch.equal(noise_sigma_hat(x, "unit"), torch.ones(2))
    with pytest.raises(ValueError, match="noise_scale must be one of"):
        noise_sigma_hat(x, "cov")


def test_run_noise_experiment_tiny(tmp_path):
    _write_tiny_reference(tmp_path)
    tasks = ("Hopper-v5", "Humanoid-v4", "Reacher-v5")
    demos = {"Hopper-v5": "data", "Humanoid-v4": "data", "Reacher-v5": 1}
    out = tmp_path / "out"
    summary = run_noise_experiment(
        out, tasks, demos, n_seeds=2, train_steps=20, n_eval_episodes=2, eta=0.5, reference_dir=tmp_path
    )
    assert json.loads((out / "noise_gym.json").read_text()) == summary
    assert (out / "noise_gym.png").stat().st_size > 0
    assert list(summary["tasks"]) == list(tasks)
    humanoid = summary["tasks"]["Humanoid-v4"]  # no data file: expert evaluated, no agents
    assert humanoid["agents"] is None and len(humanoid["expert_returns"]) == 2
    hopper, reacher = summary["tasks"]["Hopper-v5"], summary["tasks"]["Reacher-v5"]
    assert hopper["n_demo_samples"] == 50 and hopper["demo_returns"] == [30.0, 40.0]
    assert reacher["n_demo_samples"] == 50 and reacher["demos"].startswith("1 expert episodes")
    for r in (hopper, reacher):
        assert r["seeds"] == [0, 1] and r["eta"] == 0.5
        agents = r["agents"]
        assert len(agents["without_noise"]) == len(agents["with_noise"]) == 2
        assert r["mean_with_noise"] == pytest.approx(np.mean(agents["with_noise"]))
        assert r["std_without_noise"] == pytest.approx(np.std(agents["without_noise"], ddof=1))
        test = stats.ttest_rel(agents["with_noise"], agents["without_noise"])
        assert r["t"] == (pytest.approx(test.statistic) if math.isfinite(test.statistic) else None)


def test_run_noise_experiment_rejects_bad_arguments_before_writing(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="no expert for 'Pusher-v5'"):
        run_noise_experiment(out, tasks=("Reacher-v5", "Pusher-v5"), demos=1, train_steps=1)
    with pytest.raises(ValueError, match="n_seeds must be >= 2"):
        run_noise_experiment(out, tasks=("Reacher-v5",), demos=1, n_seeds=1, train_steps=1)
    with pytest.raises(ValueError, match=r"eta has no value for tasks \['Reacher-v5'\]"):
        run_noise_experiment(out, tasks=("Reacher-v5",), demos=1, train_steps=1, eta={"Pusher-v5": 1.0})
    with pytest.raises(ValueError, match="noise_scale must be one of"):
        run_noise_experiment(out, tasks=("Reacher-v5",), demos=1, train_steps=1, noise_scale="cov")
    assert not out.exists()
