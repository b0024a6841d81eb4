"""The covariate-shift measure and its PCA, against values computed by hand."""

import numpy as np
import pytest

from lerobot_chopsticks.reproduce.shift import covariate_shift, nearest_distances, pca_basis


def state(tip, obj=(0.0, 0.0, 0.0), opening=0.0):
    return np.array([*tip, 1.0, 0.0, 0.0, 0.0, opening, *obj])


def test_nearest_distances_by_hand():
    reference = np.array([[0.0, 0.0], [2.0, 0.0]])
    queries = np.array([[3.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    np.testing.assert_allclose(nearest_distances(queries, reference), [1.0, np.sqrt(2.0), 0.0])


def test_nearest_distances_match_brute_force():
    rng = np.random.default_rng(1)
    reference, queries = rng.normal(size=(300, 8)), rng.normal(size=(200, 8)) * 2
    brute = np.linalg.norm(queries[:, None] - reference[None], axis=-1).min(axis=1)
    np.testing.assert_allclose(nearest_distances(queries, reference), brute, rtol=1e-12)
    assert nearest_distances(np.empty((0, 8)), reference).shape == (0,)


def test_covariate_shift_by_hand():
    # Demonstrated tips at x = 0 and x = 2 (relative to the object): spread 1 in x, 0 elsewhere
    # (those dimensions are left unscaled).
    demos = np.stack([state((0, 0, 0)), state((2, 0, 0))])
    # Rollouts: x = 3 (nearest demo 1 away) and (1, 1) (sqrt 2 away), the second with the object
    # elsewhere on the plate: only the pose relative to the object counts.
    rollouts = np.stack([state((3, 0, 0)), state((1.5, 1.2, 0.3), obj=(0.5, 0.2, 0.3))])
    assert covariate_shift(rollouts, demos) == pytest.approx((1.0 + np.sqrt(2.0)) / 2)
    assert covariate_shift(demos, demos) == 0.0


def test_covariate_shift_scales_by_demo_spread():
    demos = np.stack([state((0, 0, 0)), state((0.02, 0, 0))])  # spread 0.01 m in x
    rollouts = np.stack([state((0.03, 0, 0))])  # 0.01 m beyond the nearest demo: one spread
    assert covariate_shift(rollouts, demos) == pytest.approx(1.0)


def test_pca_basis_finds_the_long_axis():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(500, 3)) * [5.0, 1.0, 0.1]
    mean, basis = pca_basis(points, 2)
    assert basis.shape == (2, 3)
    assert abs(basis[0, 0]) > 0.99 and abs(basis[1, 1]) > 0.99
    np.testing.assert_allclose(mean, points.mean(axis=0))
