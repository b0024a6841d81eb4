"""A row's success over training seeds and trials, with intervals (Agarwal et al. 2021, rliable).

A row's outcomes are a matrix (agents x trials) of 0/1 per object: one line per training seed,
one column per grid trial (the same trials for every agent and row). Its success is the mean of
the matrix; its 95 % interval comes from a two-level bootstrap (:func:`bootstrap_means`: agents
resampled, then trials), so it holds the seed-to-seed spread and the trials' binomial one. A row
of one agent (the expert, the replay, a k-NN: nothing random in what they are) gets the trials'
part alone. Beside the mean: rliable's IQM (25 % trimmed mean) of the agents' success rates, and
each agent's own rate.

Between two rows, rliable's probability of improvement P(X > Y): the Mann-Whitney probability
that an agent of X beats an agent of Y on an object, over their per-object success rates (the
seed is the unit), averaged over the objects, with the interval of rliable's stratified
independent bootstrap.
"""

from __future__ import annotations

import numpy as np

BOOTSTRAP_REPS = 4000  # percentile intervals stable to ~0.5 point
CONFIDENCE = 0.95


def outcomes(records: list[dict]) -> np.ndarray:
    """(agents, trials) 0/1 of one row on one object, one line per agent's record."""
    return np.array([r["successes"] for r in records], dtype=float)


def percentile_interval(draws: np.ndarray) -> np.ndarray:
    """The ``CONFIDENCE`` percentile interval of bootstrap draws."""
    tail = 100.0 * (1.0 - CONFIDENCE) / 2
    return np.percentile(draws, [tail, 100.0 - tail])


def bootstrap_means(matrices: list[np.ndarray], reps: int = BOOTSTRAP_REPS, seed: int = 0) -> np.ndarray:
    """``reps`` bootstrap means of a row's outcomes, one (agents x trials) matrix per object: per
    object, the agents resampled as whole rows and then the trials as whole columns (a two-level
    bootstrap: an agent that fails everywhere stays one agent), objects independently, their
    means pooled by their trials. rliable's ``StratifiedBootstrap`` with the trials as its tasks
    would resample an agent per trial and average a bad seed away (``tests/test_reproduce_seed_stats.py``
    shows it); for one agent the two schemes are the same."""
    rng = np.random.default_rng(seed)
    total = np.zeros(reps)
    for matrix in matrices:
        agents, trials = matrix.shape
        rows = rng.integers(agents, size=(reps, agents, 1))
        columns = rng.integers(trials, size=(reps, 1, trials))
        total += matrix[rows, columns].sum(axis=(1, 2)) / agents
    return total / sum(m.shape[1] for m in matrices)


def summarise(matrices: list[np.ndarray]) -> dict:
    """Success (%) of a row's (agents x trials) 0/1 matrices, one per object (several: pooled):
    mean, its 95 % percentile interval (:func:`bootstrap_means`), the IQM of the agents' rates
    (rliable's) and each agent's rate."""
    from rliable import metrics

    matrix = np.concatenate(matrices, axis=1)
    interval = percentile_interval(bootstrap_means(matrices))
    rates = matrix.mean(axis=1)
    return {
        "mean": 100.0 * float(matrix.mean()),
        "ci95": [round(100.0 * float(x), 1) for x in interval],
        "iqm": 100.0 * float(metrics.aggregate_iqm(rates[:, None])),
        "per_agent": [round(100.0 * float(x), 1) for x in rates],
        "agents": int(matrix.shape[0]),
        "trials_per_agent": int(matrix.shape[1]),
    }


def agent_rates(matrices: dict[str, np.ndarray]) -> np.ndarray:
    """(agents, objects) success rates of a row from its per-object outcome matrices."""
    return np.stack([m.mean(axis=1) for m in matrices.values()], axis=1)


def improvement_probabilities(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) of (..., agents_x, objects) and (..., agents_y, objects) rates: per object the
    Mann-Whitney probability (ties count a half), averaged over the objects."""
    greater = (x[..., :, None, :] > y[..., None, :, :]).mean(axis=(-3, -2))
    ties = (x[..., :, None, :] == y[..., None, :, :]).mean(axis=(-3, -2))
    return (greater + 0.5 * ties).mean(axis=-1)


def probability_of_improvement(x: dict[str, np.ndarray], y: dict[str, np.ndarray], seed: int = 0) -> dict:
    """rliable's P(X > Y) over the agents' per-object success rates, and its 95 % interval from
    rliable's ``StratifiedIndependentBootstrap`` scheme (each row's agents resampled within each
    object, independently), vectorised as :func:`bootstrap_means` is."""
    from rliable import metrics

    rates_x, rates_y = agent_rates(x), agent_rates(y)
    rng = np.random.default_rng(seed)
    draws = []
    for rates in (rates_x, rates_y):
        agents, objects = rates.shape
        draws.append(rates[rng.integers(agents, size=(BOOTSTRAP_REPS, agents, objects)), np.arange(objects)])
    interval = percentile_interval(improvement_probabilities(*draws))
    return {
        "probability": round(float(metrics.probability_of_improvement(rates_x, rates_y)), 3),
        "ci95": [round(float(v), 3) for v in interval],
    }
