"""bc_knn_ensemble: the switch at alpha, alpha's calibration, its k-NN trace in evaluation, save/load."""

from __future__ import annotations

import copy
from dataclasses import asdict

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.utils.constants import ACTION, OBS_STATE
from policy_helpers import make_dataset, train_one_epoch

from lerobot_chopsticks.policies.bc_knn_ensemble.configuration_bc_knn_ensemble import (
    BCKnnEnsembleConfig,
    EnsembleBCSettings,
    EnsembleKnnSettings,
)
from lerobot_chopsticks.policies.bc_knn_ensemble.modeling_bc_knn_ensemble import (
    CALIBRATION_QUERIES,
    BCKnnEnsemblePolicy,
    StallLatch,
)
from lerobot_chopsticks.policies.common.knn import pose_features
from lerobot_chopsticks.policies.knn.configuration_knn import KnnConfig
from lerobot_chopsticks.policies.knn.modeling_knn import KnnPolicy
from lerobot_chopsticks.policies.noise_bc.configuration_noise_bc import NoiseBCConfig
from lerobot_chopsticks.policies.noise_bc.modeling_noise_bc import NoiseBCPolicy

FEATURES = {
    "input_features": {OBS_STATE: PolicyFeature(FeatureType.STATE, (11,))},
    "output_features": {ACTION: PolicyFeature(FeatureType.ACTION, (8,))},
}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("ensemble") / "ds", n_episodes=5, length=40)


@pytest.fixture(scope="module")
def trained(dataset):
    """An ensemble after one epoch of lerobot-train-like steps (BC updates + indexing)."""
    torch.manual_seed(0)
    cfg = BCKnnEnsembleConfig(device="cpu")
    policy = make_policy(cfg, ds_meta=dataset.meta)
    pre, post = make_pre_post_processors(cfg)
    train_one_epoch(
        policy, pre, dataset, batch_size=32, optimizer=torch.optim.Adam(policy.get_optim_params())
    )
    return policy, pre, post


def noisy_states(dataset, n: int = 30) -> list[torch.Tensor]:
    generator = torch.Generator().manual_seed(3)
    return [dataset[i][OBS_STATE] + 0.01 * torch.randn(11, generator=generator) for i in range(n)]


def test_switches_to_knn_exactly_at_alpha(trained, dataset):
    policy, pre, _ = trained
    policy.prepare()
    state = pre({OBS_STATE: noisy_states(dataset)[5]})[OBS_STATE]
    history = state[:, None].expand(1, policy.config.knn.n_history, 11)
    dist, rows = policy.index.query(pose_features(history.numpy(), policy.config.knn), policy.config.knn.k)
    mean = dist.mean()
    knn_action, bc_action = policy.index.vote(dist, rows), policy.network(state)
    assert not torch.allclose(knn_action, bc_action)
    try:
        policy.config.alpha = float(mean)  # not below alpha: k-NN
        action, used = policy.act(history)
        assert used.item() and torch.equal(action, knn_action)
        policy.config.alpha = float(np.nextafter(mean, np.inf))  # just below: BC
        action, used = policy.act(history)
        assert not used.item() and torch.equal(action, bc_action)
    finally:
        policy.config.alpha = None


def test_the_disagreement_switch_follows_knn_where_the_targets_are_apart_whatever_the_distance(
    trained, dataset
):
    policy, pre, _ = trained
    policy.prepare()
    states = torch.cat([pre({OBS_STATE: s})[OBS_STATE] for s in noisy_states(dataset)])
    history = states[:, None].expand(len(states), policy.config.knn.n_history, 11)
    dist, rows = policy.index.query(pose_features(history.numpy(), policy.config.knn), policy.config.knn.k)
    knn_action, bc_action = policy.index.vote(dist, rows), policy.network(states).detach()
    apart = (knn_action[:, :3] - bc_action[:, :3]).norm(dim=-1).numpy()
    far = dist.mean(-1) >= policy.alpha
    threshold = float(np.median(apart))  # half the states each way
    try:
        policy.config.disagreement_m = threshold
        for switch, expected in (
            ("distance", far),
            ("disagreement", apart >= threshold),
            ("either", far | (apart >= threshold)),
        ):
            policy.config.switch = switch
            action, used = policy.act(history)
            np.testing.assert_array_equal(used, expected)
            assert torch.equal(
                action, torch.where(torch.from_numpy(expected[:, None]), knn_action, bc_action)
            )
        assert 0 < (apart >= threshold).sum() < len(states) and (far != (apart >= threshold)).any()
    finally:
        policy.config.switch, policy.config.disagreement_m = "distance", 0.003


def test_the_stall_switch_follows_knn_until_the_pose_holds_still_then_bc_until_reset(trained, dataset):
    """Two episodes side by side, in the policy's (object) frame: the first holds still over steps
    3-11 and moves again from 12; in the second the object moves 1.5 mm every step and the tip with
    it (a lift: still in the object frame, moving in the robot's). The first hands over to the BC at
    step 7, when its last stall_steps (5) states are still, and keeps the BC when it moves again;
    the second keeps the k-NN; reset gives the first back to the k-NN."""
    policy, pre, _ = trained
    assert policy.config.frame == "object"
    start = pre({OBS_STATE: dataset[10][OBS_STATE]})[OBS_STATE][0]
    tip_step, object_step = torch.zeros(11), torch.zeros(11)
    tip_step[0], object_step[10] = 0.0015, 0.0015

    def states(t: int) -> torch.Tensor:
        return torch.stack([start + tip_step * (t if t < 3 or t >= 12 else 3), start + object_step * t])

    policy.config.switch, policy.stall = (
        "stall",
        StallLatch(5, policy.config.stall_m, policy.config.stall_rad),
    )
    try:
        policy.reset()
        used = []
        for t in range(15):
            action = policy.select_action({OBS_STATE: states(t)})
            used.append(policy.last_used_knn)
            if not used[-1][0]:
                assert torch.equal(action[0], policy.network(states(t))[0])
        assert [u[0] for u in used] == [True] * 7 + [False] * 8
        assert all(u[1] for u in used)
        policy.reset()
        policy.select_action({OBS_STATE: states(20)})
        assert policy.last_used_knn.all()
    finally:
        policy.config.switch = "distance"
        policy.stall = StallLatch(policy.config.stall_steps, policy.config.stall_m, policy.config.stall_rad)
        policy.reset()


def test_alpha_is_calibrated_on_held_out_episodes_and_saved(trained, tmp_path):
    policy, pre, post = trained
    policy.prepare()
    distances = policy.index.held_out_distances(
        policy.config.knn.k, policy.config.alpha_holdout_fraction, CALIBRATION_QUERIES
    )
    assert 0 < len(distances) < len(policy.index)
    assert policy.alpha == pytest.approx(np.quantile(distances, policy.config.alpha_quantile), rel=1e-6)
    for saved in (policy, pre, post):
        saved.save_pretrained(tmp_path)
    loaded = BCKnnEnsemblePolicy.from_pretrained(tmp_path)
    assert loaded.config.alpha is None and loaded.alpha == policy.alpha


def test_save_then_load_gives_identical_actions(trained, dataset, tmp_path):
    policy, pre, post = trained
    for saved in (policy, pre, post):
        saved.save_pretrained(tmp_path)
    loaded = BCKnnEnsemblePolicy.from_pretrained(tmp_path)
    pre2, post2 = make_pre_post_processors(loaded.config, pretrained_path=str(tmp_path))
    policy.reset()
    loaded.reset()
    for state in noisy_states(dataset, 10):
        expected = post(policy.select_action(pre({OBS_STATE: state})))
        torch.testing.assert_close(
            post2(loaded.select_action(pre2({OBS_STATE: state}))), expected, rtol=0, atol=0
        )


def test_a_trace_reports_per_episode_how_often_it_used_knn(trained, dataset):
    from lerobot_chopsticks.reproduce.evaluate import KnnTrace

    policy, pre, _ = trained
    policy = copy.deepcopy(policy)  # the trace wraps this instance's methods
    trace = KnnTrace(policy)
    policy.reset()
    states = noisy_states(dataset)
    distances = []
    for state in states:  # the threshold in the middle of this episode's distances: both branches
        history = policy.history.push(pre({OBS_STATE: state})[OBS_STATE])
        distances.append(
            policy.index.query(pose_features(history, policy.config.knn), policy.config.knn.k)[0].mean()
        )
    policy.reset()
    policy.config.alpha = float(np.median(distances))
    for state in states:
        policy.select_action(pre({OBS_STATE: state}))
    used = [d >= policy.alpha for d in distances]
    expected = {
        "steps": len(states),
        "knn_steps": sum(used),
        "knn_fraction": sum(used) / len(states),
        "switches_to_knn": sum(u and not p for u, p in zip(used, [False, *used[:-1]], strict=True)),
    }
    assert 0 < expected["knn_steps"] < len(states)
    assert trace.episode_reports() == []  # the running episode is not closed yet
    policy.reset()  # closes it, as LeRobot's rollout does before the next batch
    assert trace.episode_reports() == [expected]
    assert trace.traces[0].tolist() == used


def test_from_agents_gives_the_trained_ensemble_bit_for_bit(trained, dataset):
    """A noise_bc and a knn agent with the ensemble's settings, trained as it was (same seed, data,
    batches), combine into that ensemble: what the reproduction pipeline does instead of training
    the ensemble's BC a second time."""
    ensemble, pre, _ = trained
    torch.manual_seed(0)
    bc = make_policy(
        NoiseBCConfig(device="cpu", frame="object", **asdict(ensemble.config.bc)), ds_meta=dataset.meta
    )
    train_one_epoch(bc, pre, dataset, batch_size=32, optimizer=torch.optim.Adam(bc.get_optim_params()))
    knn = make_policy(
        KnnConfig(device="cpu", frame="object", **asdict(ensemble.config.knn)), ds_meta=dataset.meta
    )
    train_one_epoch(knn, pre, dataset, batch_size=32)
    assembled = BCKnnEnsemblePolicy.from_agents(ensemble.config, bc, knn)
    assembled.prepare()
    ensemble.prepare()
    expected = ensemble.state_dict()
    assert assembled.state_dict().keys() == expected.keys()
    for key, value in assembled.state_dict().items():
        assert torch.equal(value, expected[key]), key
    assert assembled.config.input_features == bc.config.input_features


def test_from_agents_needs_a_config_that_describes_both_agents():
    bc = NoiseBCPolicy(
        NoiseBCConfig(device="cpu", frame="robot", **asdict(EnsembleBCSettings(noise_eta=0.2)), **FEATURES)
    )
    knn = KnnPolicy(KnnConfig(device="cpu", frame="object", **asdict(EnsembleKnnSettings(k=3)), **FEATURES))
    with pytest.raises(ValueError, match=r"^the ensemble's config does not describe its agents: ") as error:
        BCKnnEnsemblePolicy.from_agents(BCKnnEnsembleConfig(device="cpu"), bc, knn)
    assert str(error.value).split(": ", 1)[1].split("; ") == [
        "bc.noise_eta: 0.1, the agent's 0.2",
        "knn.k: 5, the agent's 3",
        "frame: 'object', the noise_bc agent's 'robot'",
    ]


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"frame": "world"}, r"^frame must be one of \('robot', 'object'\), got 'world'$"),
        ({"bc": EnsembleBCSettings(noise_fraction=1.5)}, r"^noise_fraction must be in \[0, 1\], got 1\.5$"),
        ({"knn": EnsembleKnnSettings(k=0)}, r"^k must be >= 1, got 0$"),
        ({"knn": EnsembleKnnSettings(object_weight=-1.0)}, r"^object_weight must be >= 0, got -1\.0$"),
        ({"alpha": -1.0}, r"^alpha must be >= 0 or None \(calibrate\), got -1\.0$"),
        ({"alpha_quantile": 0.0}, r"^alpha_quantile must be in \(0, 1\], got 0\.0$"),
        ({"alpha_quantile": 1.5}, r"^alpha_quantile must be in \(0, 1\], got 1\.5$"),
        ({"alpha_holdout_fraction": 0.0}, r"^alpha_holdout_fraction must be in \(0, 1\), got 0\.0$"),
        ({"alpha_holdout_fraction": 1.0}, r"^alpha_holdout_fraction must be in \(0, 1\), got 1\.0$"),
        ({"switch": "vote"}, r"^switch must be one of distance, disagreement, either, stall, got 'vote'$"),
        ({"disagreement_m": 0.0}, r"^disagreement_m must be > 0, got 0\.0$"),
        ({"stall_steps": 1}, r"^stall_steps must be >= 2, got 1$"),
        ({"stall_rad": 0.0}, r"^stall_m and stall_rad must be > 0, got 0\.001, 0\.0$"),
    ],
)
def test_config_settings_are_checked(settings, message):
    """Every check of the config (its frame, BC part, k-NN part, alpha, alpha's calibration)."""
    with pytest.raises(ValueError, match=message):
        BCKnnEnsembleConfig(**settings)


def test_config_accepts_the_bounds():
    """The bounds themselves are valid, and kept as given (alpha 0: always the k-NN)."""
    config = BCKnnEnsembleConfig(alpha=0.0, alpha_quantile=1.0, alpha_holdout_fraction=0.5)
    assert (config.alpha, config.alpha_quantile, config.alpha_holdout_fraction) == (0.0, 1.0, 0.5)


def test_calibration_needs_two_episodes():
    policy = BCKnnEnsemblePolicy(BCKnnEnsembleConfig(device="cpu", **FEATURES))
    policy.index.add(torch.ones(4, 11), torch.ones(4, 8), torch.arange(4), torch.zeros(4, dtype=torch.long))
    with pytest.raises(ValueError, match=r"cannot calibrate alpha .*2 indexed episodes.*policy\.alpha"):
        policy.prepare()


def test_evaluation_gives_each_episode_its_knn_share(trained, tmp_path):
    """Batches of two over three episodes: the last batch's extra episode is left out."""
    from lerobot_chopsticks.envs import ChopsticksEnvConfig
    from lerobot_chopsticks.reproduce.evaluate import run_eval_policy

    policy, pre, post = trained
    for saved in (policy, pre, post):
        saved.save_pretrained(tmp_path)
    env_cfg = ChopsticksEnvConfig(task="cube", placement="random", episode_length=15)
    shares = run_eval_policy(env_cfg, tmp_path, episodes=3, start_seed=0, batch_size=2)["knn_share"]
    assert len(shares) == 3
    assert all(share in {k / 15 for k in range(16)} for share in shares)


def test_knn_shares_cut_each_trace_at_its_episodes_end():
    from lerobot_chopsticks.reproduce.evaluate import knn_shares

    # one batch of two envs stepped 4 times: env 0 done after 2 steps, env 1 after 4; LeRobot's
    # episode data holds each episode's steps and its last observation
    traces = [np.array([True, False, True, True]), np.array([True, True, False, False])]
    episode_index = np.array([0, 0, 0, 1, 1, 1, 1, 1])
    assert knn_shares(traces, episode_index, episodes=2) == [0.5, 0.5]
    assert knn_shares(traces, episode_index, episodes=1) == [0.5]
    with pytest.raises(ValueError, match=r"^the ensemble traced 1 episodes of 2$"):
        knn_shares(traces[:1], episode_index, episodes=2)  # never an episode dropped silently
