"""A row's statistics over agents and trials (reproduce/seed_stats.py) against rliable's own."""

import numpy as np
import pytest

from lerobot_chopsticks.reproduce.seed_stats import bootstrap_means, summarise


def test_one_agents_interval_is_rliables_over_the_trials():
    from rliable import library

    matrix = (np.random.default_rng(0).random((1, 100)) < 0.7).astype(float)
    np.random.seed(1)
    _, theirs = library.get_interval_estimates(
        {"row": matrix}, lambda s: np.array([s.mean()]), task_bootstrap=True, reps=4000
    )
    ours = np.percentile(bootstrap_means([matrix], reps=4000), [2.5, 97.5])
    np.testing.assert_allclose(ours, theirs["row"][:, 0], atol=0.015)  # bootstrap noise: ~1 point


def test_a_bad_seed_widens_the_interval_where_rliables_per_trial_scheme_averages_it_away():
    """Five agents, three succeed everywhere and two nowhere: the row is 60 % but an experiment with
    other seeds could give 20 or 100 %. Resampling agents as units says so; rliable's stratified
    bootstrap with the trials as its tasks draws an agent per trial and gives a narrow interval."""
    from rliable import library

    rng = np.random.default_rng(0)
    apart = np.repeat([[1.0], [1.0], [1.0], [0.0], [0.0]], 25, axis=1)
    alike = (rng.random((5, 25)) < 0.6).astype(float)
    width = {
        name: np.ptp(np.percentile(bootstrap_means([m]), [2.5, 97.5]))
        for name, m in (("apart", apart), ("alike", alike))
    }
    assert width["apart"] > 0.6 and width["apart"] > 2 * width["alike"]
    np.random.seed(1)
    _, theirs = library.get_interval_estimates(
        {"row": apart}, lambda s: np.array([s.mean()]), task_bootstrap=True, reps=2000
    )
    assert np.ptp(theirs["row"]) < 0.25


def test_summary_of_agents_and_trials():
    matrix = np.array([[1, 1, 0, 0], [1, 1, 1, 1], [0, 0, 0, 0], [1, 0, 0, 0], [1, 1, 1, 0]], dtype=float)
    found = summarise([matrix])
    assert found["mean"] == pytest.approx(50.0) and found["per_agent"] == [50.0, 100.0, 0.0, 25.0, 75.0]
    assert found["iqm"] == pytest.approx(50.0)  # the middle three rates: 25, 50, 75
    assert found["ci95"][0] < 50.0 < found["ci95"][1] and (found["agents"], found["trials_per_agent"]) == (
        5,
        4,
    )
    assert summarise([matrix]) == found  # seeded: the same report twice
    assert summarise([np.ones((1, 10))])["ci95"] == [100.0, 100.0]
    pooled = summarise([matrix, np.ones((5, 4))])  # two objects: each seed's agent on each
    assert pooled["mean"] == pytest.approx(75.0) and pooled["per_agent"][2] == 50.0


def test_probability_of_improvement_and_its_interval_are_rliables():
    from rliable import library, metrics

    from lerobot_chopsticks.reproduce.seed_stats import agent_rates, probability_of_improvement

    rng = np.random.default_rng(2)
    x = {o: (rng.random((5, 25)) < p).astype(float) for o, p in zip("abc", (0.7, 0.5, 0.6), strict=True)}
    y = {o: (rng.random((4, 25)) < p).astype(float) for o, p in zip("abc", (0.5, 0.5, 0.4), strict=True)}
    found = probability_of_improvement(x, y)
    assert found["probability"] == pytest.approx(
        metrics.probability_of_improvement(agent_rates(x), agent_rates(y)), abs=1e-3
    )
    np.random.seed(3)
    _, theirs = library.get_interval_estimates(
        {"pair": (agent_rates(x), agent_rates(y))}, metrics.probability_of_improvement, reps=2000
    )
    np.testing.assert_allclose(found["ci95"], np.ravel(theirs["pair"]), atol=0.03)
