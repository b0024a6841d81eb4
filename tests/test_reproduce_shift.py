"""The covariate-shift measure and its PCA, against values computed by hand."""

import numpy as np
import pytest

from lerobot_chopsticks.reproduce.shift import (
    SAMPLE,
    ShiftReference,
    covariate_shift,
    pca_basis,
    relative_pose,
)


def state(tip, obj=(0.0, 0.0, 0.0), opening=0.0):
    return np.array([*tip, 1.0, 0.0, 0.0, 0.0, opening, *obj])


def test_one_reference_serves_every_row_and_matches_brute_force():
    rng = np.random.default_rng(1)
    demos = np.concatenate(
        [rng.normal(size=(300, 3)), rng.normal(size=(300, 5)), rng.normal(size=(300, 3))], 1
    )
    rollouts = demos[:200] + rng.normal(size=(200, 11))
    reference = ShiftReference(demos)
    scale = relative_pose(demos).std(axis=0)
    brute = np.linalg.norm(
        relative_pose(rollouts)[:, None] / scale - relative_pose(demos)[None] / scale, axis=-1
    ).min(axis=1)
    assert reference.shift(rollouts) == pytest.approx(brute.mean(), rel=1e-12)
    assert reference.shift(rollouts[:50]) == covariate_shift(rollouts[:50], demos)
    assert np.isnan(reference.shift(np.empty((0, 11))))


def test_many_rollout_states_are_sampled_and_the_estimate_holds():
    rng = np.random.default_rng(2)
    demos = rng.normal(size=(2000, 11))
    rollouts = rng.normal(size=(4 * SAMPLE, 11)) * 1.5
    reference = ShiftReference(demos)
    every_state = reference.shift(rollouts, sample=None)
    estimate = reference.shift(rollouts)
    assert estimate != every_state and estimate == pytest.approx(every_state, rel=0.01)
    assert reference.shift(rollouts) == estimate  # a fixed sample: the report is reproducible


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
