"""noise_bc: loss, noise-injection semantics, statistics of the policy's frame, save/load."""

from __future__ import annotations

import math

import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.utils.constants import ACTION, OBS_STATE
from policy_helpers import make_dataset

from lerobot_chopsticks.layout import OPENING, STATE_NAMES
from lerobot_chopsticks.policies.common.bc import pose_loss, rotation_difference
from lerobot_chopsticks.policies.common.stats import frame_state_stats
from lerobot_chopsticks.policies.noise_bc.configuration_noise_bc import NoiseBCConfig
from lerobot_chopsticks.policies.noise_bc.modeling_noise_bc import NoiseBCPolicy

FEATURES = {
    "input_features": {OBS_STATE: PolicyFeature(FeatureType.STATE, (11,))},
    "output_features": {ACTION: PolicyFeature(FeatureType.ACTION, (8,))},
}
SIGMA_HAT = torch.linspace(0.01, 0.5, 11)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("noise_bc") / "ds", n_episodes=4, length=50)


def policy_with_stats(**overrides) -> NoiseBCPolicy:
    policy = NoiseBCPolicy(NoiseBCConfig(device="cpu", **FEATURES, **overrides))
    policy.network.set_state_stats({"mean": torch.zeros(11), "std": SIGMA_HAT})
    return policy


def random_batch(n: int, seed: int = 0) -> dict[str, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    action = torch.randn(n, 8, generator=generator)
    action[:, 3:7] = torch.nn.functional.normalize(action[:, 3:7], dim=-1)
    return {OBS_STATE: torch.randn(n, 11, generator=generator), ACTION: action}


def network_inputs(
    policy: NoiseBCPolicy, batch: dict[str, torch.Tensor]
) -> tuple[torch.Tensor, torch.Tensor]:
    """The states the network saw in one forward pass, and the returned loss."""
    seen = []
    handle = policy.network.register_forward_pre_hook(lambda module, args: seen.append(args[0].clone()))
    loss, _ = policy.forward(batch)
    handle.remove()
    return seen[0], loss


def test_noise_hits_the_configured_fraction_with_the_configured_scale_and_keeps_labels():
    torch.manual_seed(0)
    eta, fraction, n = 0.5, 0.2, 1000
    policy = policy_with_stats(noise_eta=eta, noise_fraction=fraction)
    policy.train()
    deltas = []
    for seed in range(10):
        batch = random_batch(n, seed)
        labels = batch[ACTION].clone()
        seen, loss = network_inputs(policy, batch)
        delta = seen - batch[OBS_STATE]
        noisy = (delta != 0).any(dim=1)
        assert noisy.sum() == round(fraction * n)
        deltas.append(delta[noisy])
        torch.testing.assert_close(batch[ACTION], labels)  # labels untouched ...
        expected, _ = pose_loss(policy.network(seen), labels, 100.0, 1.0, 0.25)
        torch.testing.assert_close(loss, expected)  # ... and the loss is against them
    std = torch.cat(deltas).std(dim=0)
    torch.testing.assert_close(std, eta * SIGMA_HAT, rtol=0.06, atol=0.0)


def test_noise_dims_restricts_the_noise():
    names = [STATE_NAMES[0], STATE_NAMES[OPENING]]
    policy = policy_with_stats(noise_eta=0.5, noise_fraction=1.0, noise_dims=names)
    policy.train()
    batch = random_batch(64)
    seen, _ = network_inputs(policy, batch)
    changed = (seen != batch[OBS_STATE]).any(dim=0)
    assert [name for name, c in zip(STATE_NAMES, changed, strict=True) if c] == names


def test_opening_noise_eta_sets_the_openings_own_scale():
    eta, opening_eta = 0.1, 1.0
    policy = policy_with_stats(noise_eta=eta, noise_fraction=1.0, opening_noise_eta=opening_eta)
    policy.train()
    deltas = torch.cat(
        [
            network_inputs(policy, random_batch(1000, seed))[0] - random_batch(1000, seed)[OBS_STATE]
            for seed in range(5)
        ]
    )
    expected = eta * SIGMA_HAT
    expected[OPENING] = opening_eta * SIGMA_HAT[OPENING]
    torch.testing.assert_close(deltas.std(dim=0), expected, rtol=0.06, atol=0.0)


def test_opening_noise_eta_needs_noise():
    with pytest.raises(ValueError, match="opening_noise_eta"):
        NoiseBCConfig(opening_noise_eta=1.0)


@pytest.mark.parametrize("residual", [False, True])
def test_residual_pose_adds_the_mlp_to_the_states_pose_but_not_to_the_opening(residual):
    policy = policy_with_stats(residual_pose=residual)
    last = policy.network.mlp[-1]
    torch.nn.init.zeros_(last.weight)
    with torch.no_grad():
        last.bias.copy_(torch.tensor([0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.3]))
    state = random_batch(8)[OBS_STATE]
    out = policy.network(state)
    if residual:  # the state's pose moved by the MLP's output times the residual scales
        torch.testing.assert_close(out[:, 0], state[:, 0] + 0.005)
        torch.testing.assert_close(out[:, 1:3], state[:, 1:3])
        quat = state[:, 3:7] + torch.tensor([0.1, 0.0, 0.0, 0.0])
        torch.testing.assert_close(out[:, 3:7], torch.nn.functional.normalize(quat, dim=-1))
    else:
        torch.testing.assert_close(out[:, :3], torch.tensor([0.5, 0.0, 0.0]).expand(8, 3))
        torch.testing.assert_close(out[:, 3:7], torch.tensor([1.0, 0.0, 0.0, 0.0]).expand(8, 4))
    torch.testing.assert_close(out[:, OPENING], torch.full((8,), 0.3))  # absolute either way


def test_eta_zero_is_plain_bc():
    policy = policy_with_stats(noise_eta=0.0, noise_fraction=0.2)
    batch = random_batch(256)
    policy.train()
    seen, train_loss = network_inputs(policy, batch)
    torch.testing.assert_close(seen, batch[OBS_STATE], rtol=0, atol=0)
    policy.eval()
    eval_loss, _ = policy.forward(batch)
    assert train_loss.item() == eval_loss.item()


def test_no_noise_in_eval_mode():
    policy = policy_with_stats(noise_eta=1.0, noise_fraction=1.0)
    policy.eval()
    batch = random_batch(32)
    seen, _ = network_inputs(policy, batch)
    torch.testing.assert_close(seen, batch[OBS_STATE], rtol=0, atol=0)


def test_rotation_difference_is_sign_invariant_half_angle_sine_squared():
    q = torch.nn.functional.normalize(torch.randn(16, 4), dim=-1)
    torch.testing.assert_close(rotation_difference(q, -q), torch.zeros(16), atol=1e-6, rtol=0)
    angle = 0.3
    about_z = torch.tensor([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])
    w1, x1, y1, z1 = about_z
    w2, x2, y2, z2 = q.unbind(-1)
    rotated = torch.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        dim=-1,
    )
    expected = torch.full((16,), math.sin(angle / 2) ** 2)
    torch.testing.assert_close(rotation_difference(q, -rotated), expected, atol=1e-6, rtol=1e-5)


def test_loss_weights_select_the_parts():
    pred, target = random_batch(8)[ACTION], random_batch(8, seed=1)[ACTION]
    position = (pred[:, :3] - target[:, :3]).square().sum(-1).mean()
    rotation = rotation_difference(pred[:, 3:7], target[:, 3:7]).mean()
    opening = (pred[:, 7] - target[:, 7]).square().mean()
    torch.testing.assert_close(pose_loss(pred, target, 2.0, 0.0, 0.0)[0], 2 * position)
    torch.testing.assert_close(pose_loss(pred, target, 0.0, 3.0, 0.0)[0], 3 * rotation)
    torch.testing.assert_close(pose_loss(pred, target, 0.0, 0.0, 4.0)[0], 4 * opening)


def test_training_fits_a_batch():
    torch.manual_seed(0)
    policy = policy_with_stats()
    batch = random_batch(64)
    optimizer = torch.optim.Adam(policy.parameters(), lr=3e-3)
    policy.train()
    first, _ = policy.forward(batch)
    for _ in range(300):
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert loss.item() < 0.2 * first.item()


def test_policy_from_a_dataset_normalises_with_its_frames_statistics(dataset):
    policy = make_policy(NoiseBCConfig(frame="object", device="cpu"), ds_meta=dataset.meta)
    stats = frame_state_stats(dataset.meta, "object")
    torch.testing.assert_close(policy.network.state_mean, torch.tensor(stats["mean"], dtype=torch.float32))
    torch.testing.assert_close(policy.network.state_std, torch.tensor(stats["std"], dtype=torch.float32))


def test_save_then_load_gives_identical_actions(dataset, tmp_path):
    cfg = NoiseBCConfig(frame="object", noise_eta=0.1, hidden_dims=[16, 8], device="cpu")
    policy = make_policy(cfg, ds_meta=dataset.meta)
    pre, post = make_pre_post_processors(cfg)
    for saved in (policy, pre, post):
        saved.save_pretrained(tmp_path)
    loaded = NoiseBCPolicy.from_pretrained(tmp_path)
    pre2, post2 = make_pre_post_processors(loaded.config, pretrained_path=str(tmp_path))
    assert loaded.config.hidden_dims == [16, 8] and loaded.config.noise_eta == 0.1
    policy.eval()
    for i in (0, 17, 99):
        obs = {OBS_STATE: dataset[i][OBS_STATE]}
        expected = post(policy.select_action(pre(obs)))
        torch.testing.assert_close(post2(loaded.select_action(pre2(obs))), expected, rtol=0, atol=0)


def test_a_policy_without_statistics_refuses_to_act():
    policy = NoiseBCPolicy(NoiseBCConfig(device="cpu", **FEATURES))
    with pytest.raises(RuntimeError, match="statistics"):
        policy.select_action({OBS_STATE: torch.zeros(1, 11)})


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="noise_dims"):
        NoiseBCConfig(noise_dims=["no_such_dimension"])
    with pytest.raises(ValueError, match="noise_fraction"):
        NoiseBCConfig(noise_fraction=1.5)
    with pytest.raises(ValueError, match=r"observation\.state"):
        NoiseBCPolicy(NoiseBCConfig(device="cpu", output_features=FEATURES["output_features"]))
