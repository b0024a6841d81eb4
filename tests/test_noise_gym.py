import json
import math

import numpy as np
import pytest
import torch
from scipy import stats

from lerobot_chopsticks.noise_gym import run_noise_experiment
from lerobot_chopsticks.noise_gym.bc import train_bc
from lerobot_chopsticks.noise_gym.experts import linearize_env_step, make_expert
from lerobot_chopsticks.noise_gym.rollout import rollout
from lerobot_chopsticks.noise_gym.stats import paired_ttest


def test_paired_ttest_matches_hand_computed_values():
    # d = [2, 3, 1]: mean 2, sd 1, t = 2 / (1 / sqrt 3); df 2: p = 1 - t / sqrt(2 + t^2)
    r = paired_ttest([3, 5, 4], [1, 2, 3])
    assert r.n == 3 and r.mean_diff == 2 and r.sd_diff == pytest.approx(1.0)
    assert r.t == pytest.approx(2 * math.sqrt(3))
    assert r.p == pytest.approx(1 - math.sqrt(12 / 14))
    # d = [1, 3]: t = 2 / (sqrt 2 / sqrt 2) = 2; df 1 (Cauchy): p = 1 - 2 atan(t) / pi
    r = paired_ttest([2, 5], [1, 2])
    assert r.t == pytest.approx(2.0)
    assert r.p == pytest.approx(1 - 2 * math.atan(2) / math.pi)
    # the sign follows treated - control
    assert paired_ttest([1, 2], [2, 5]).t == pytest.approx(-2.0)


def test_paired_ttest_matches_scipy():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=7), rng.normal(size=7)
    ours, ref = paired_ttest(a, b), stats.ttest_rel(a, b)
    assert ours.t == pytest.approx(ref.statistic) and ours.p == pytest.approx(ref.pvalue)


def test_paired_ttest_degenerate_and_bad_input():
    same = paired_ttest([1.0, 2.0], [1.0, 2.0])
    assert math.isnan(same.t) and math.isnan(same.p)
    shifted = paired_ttest([2.0, 3.0], [1.0, 2.0])
    assert shifted.t == math.inf and shifted.p == 0.0
    with pytest.raises(ValueError, match="at least 2"):
        paired_ttest([1.0], [2.0])
    with pytest.raises(ValueError, match="equal length"):
        paired_ttest([1.0, 2.0], [1.0, 2.0, 3.0])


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


def test_make_expert_rejects_unknown_task():
    with pytest.raises(ValueError, match="no expert for 'Hopper-v5'"):
        make_expert("Hopper-v5")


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


def test_run_noise_experiment_tiny(tmp_path):
    tasks = ("InvertedPendulum-v5", "Reacher-v5")
    summary = run_noise_experiment(
        tmp_path, tasks=tasks, n_demos=1, n_seeds=2, train_steps=20, n_eval_episodes=2, eta=0.5
    )
    assert json.loads((tmp_path / "noise_gym.json").read_text()) == summary
    assert (tmp_path / "noise_gym.png").stat().st_size > 0
    assert list(summary["tasks"]) == list(tasks)
    for r in summary["tasks"].values():
        assert r["seeds"] == [0, 1] and r["n"] == 2 and r["eta"] == 0.5
        assert len(r["without_noise"]) == len(r["with_noise"]) == 2
        assert r["mean_with_noise"] == pytest.approx(np.mean(r["with_noise"]))
        assert r["std_without_noise"] == pytest.approx(np.std(r["without_noise"], ddof=1))
        test = paired_ttest(r["with_noise"], r["without_noise"])
        assert r["mean_diff"] == pytest.approx(test.mean_diff)
        assert r["t"] == (pytest.approx(test.t) if math.isfinite(test.t) else None)
    assert summary["tasks"]["Reacher-v5"]["n_demo_samples"] == 50


def test_run_noise_experiment_rejects_bad_arguments_before_writing(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="no expert for 'Hopper-v5'"):
        run_noise_experiment(out, tasks=("Reacher-v5", "Hopper-v5"), n_demos=1, train_steps=1)
    with pytest.raises(ValueError, match="n_seeds must be >= 2"):
        run_noise_experiment(out, tasks=("Reacher-v5",), n_demos=1, n_seeds=1, train_steps=1)
    with pytest.raises(ValueError, match=r"eta has no value for tasks \['Reacher-v5'\]"):
        run_noise_experiment(out, tasks=("Reacher-v5",), n_demos=1, train_steps=1, eta={"Pusher-v5": 1.0})
    assert not out.exists()
