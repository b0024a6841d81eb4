"""The gymnasium env: state layout, placements, bad actions, workspace clamp, physics blow-ups,
the env checker, offscreen rendering and determinism."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is imported; `make test` sets it too

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lerobot_chopsticks import layout
from lerobot_chopsticks.envs import GYM_ID, ChopsticksEnvConfig
from lerobot_chopsticks.sim.env import OPENING_RANGE, WORKSPACE_HIGH, ChopsticksEnv
from lerobot_chopsticks.sim.expert import ScriptedExpert
from lerobot_chopsticks.sim.scene import plate_of


def exact_env(**kwargs) -> ChopsticksEnv:
    """No model error and no actuation noise: the state is the simulation's ground truth."""
    return ChopsticksEnv(model_error=0.0, actuation_noise=0.0, **kwargs)


def hold_action(env: ChopsticksEnv) -> np.ndarray:
    return env.state[layout.POSE].copy()


def rollout(env: ChopsticksEnv, seed: int, steps: int) -> np.ndarray:
    """States of ``steps`` scripted-expert steps after ``reset(seed)``."""
    obs, _ = env.reset(seed=seed)
    expert = ScriptedExpert(env.task, seed=seed)
    states = [obs["agent_pos"]]
    for _ in range(steps):
        obs, *_ = env.step(expert.act(obs["agent_pos"]))
        states.append(obs["agent_pos"])
    return np.array(states)


# ------------------------------------------------------------------------------------- layout
def test_layout_names_and_slices():
    assert len(layout.STATE_NAMES) == layout.STATE_DIM == 11
    assert len(layout.ACTION_NAMES) == layout.ACTION_DIM == 8
    assert len(set(layout.STATE_NAMES)) == 11
    assert all(name.endswith(".pos") for name in layout.STATE_NAMES)  # LeRobot rollout passes *.pos
    assert layout.STATE_NAMES[layout.POSE] == layout.ACTION_NAMES
    assert layout.STATE_NAMES[layout.POS] == ("tip_x.pos", "tip_y.pos", "tip_z.pos")
    assert layout.STATE_NAMES[layout.QUAT] == ("quat_w.pos", "quat_x.pos", "quat_y.pos", "quat_z.pos")
    assert layout.STATE_NAMES[layout.OPENING] == "opening.pos"
    assert layout.STATE_NAMES[layout.OBJECT] == layout.OBJECT_NAMES
    assert set(layout.UNITS) == set(layout.STATE_NAMES)


def test_quaternion_canonicalisation():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(100, 4))
    canonical = layout.canonicalize_quat(q)
    np.testing.assert_allclose(np.linalg.norm(canonical, axis=1), 1.0)
    assert np.all(canonical[:, 0] >= 0)
    np.testing.assert_allclose(layout.canonicalize_quat(-q), canonical)  # q and -q: one rotation
    np.testing.assert_allclose(np.abs(np.sum(canonical * q, axis=1)), np.linalg.norm(q, axis=1))

    pose = np.array([0.5, 0.0, 0.1, -0.5, -0.5, 0.5, -0.5, 0.2])
    state = layout.make_state(pose, np.array([0.4, 0.1, 0.01]))
    np.testing.assert_allclose(state[layout.QUAT], [0.5, 0.5, -0.5, 0.5])
    np.testing.assert_array_equal(state[layout.OBJECT], [0.4, 0.1, 0.01])


def test_observation_is_the_11d_state_in_layout_order_and_the_object_position():
    env = exact_env()
    obs, _ = env.reset(seed=3)
    assert set(obs) == {"agent_pos", "environment_state"} and obs["agent_pos"].shape == (11,)
    assert obs["agent_pos"].dtype == np.float64 and obs in env.observation_space
    np.testing.assert_array_equal(obs["environment_state"], obs["agent_pos"][layout.OBJECT])
    for _ in range(20):
        obs, *_ = env.step(hold_action(env) + np.r_[0.002, 0.0, 0.0, np.zeros(5)])
    state, data = obs["agent_pos"], env.data
    mujoco.mj_kinematics(env.model, data)  # mj_step leaves xpos of the last substep's start
    np.testing.assert_allclose(state[layout.POS], data.site("tip").xpos, atol=1e-9)
    site_quat = np.empty(4)
    mujoco.mju_mat2Quat(site_quat, data.site("tip").xmat)
    np.testing.assert_allclose(state[layout.QUAT], layout.canonicalize_quat(site_quat), atol=1e-9)
    assert state[layout.QUAT][0] >= 0
    assert state[layout.OPENING] == pytest.approx(data.joint("opening").qpos[0])
    np.testing.assert_allclose(state[layout.OBJECT], data.body("object").xpos, atol=1e-12)


# ---------------------------------------------------------------------------------- placement
def test_grid_placement_is_cell_seed_mod_25_and_deterministic():
    env, other = ChopsticksEnv(placement="grid"), ChopsticksEnv(placement="grid")
    plate = plate_of("cube")
    cells = set()
    for seed in range(25):
        obs, info = env.reset(seed=seed)
        np.testing.assert_allclose(info["object_xy"], plate.grid_xy(seed))
        np.testing.assert_allclose(obs["agent_pos"][8:10], plate.grid_xy(seed))
        assert np.all(np.abs(info["object_xy"] - plate.center) < plate.half_side)
        cells.add(tuple(np.round(info["object_xy"], 6)))
        np.testing.assert_array_equal(other.reset(seed=seed)[0]["agent_pos"], obs["agent_pos"])
    assert len(cells) == 25  # 25 consecutive seeds visit every cell once
    np.testing.assert_allclose(env.reset(seed=37)[1]["object_xy"], plate.grid_xy(12))
    assert plate.grid_xy(12) == pytest.approx(plate.center)  # cell 12 is the centre


def test_random_placement_is_seeded_and_on_the_plate():
    env = ChopsticksEnv(placement="random")
    plate = plate_of("cube")
    xys = [env.reset(seed=seed)[1]["object_xy"] for seed in range(30)]
    assert all(np.all(np.abs(xy - plate.center) <= plate.half_side - 0.02) for xy in xys)
    assert len({tuple(xy) for xy in xys}) == 30
    np.testing.assert_array_equal(env.reset(seed=4)[1]["object_xy"], xys[4])


def test_object_xy_option_overrides_the_placement_only():
    env = exact_env(placement="grid")
    obs, info = env.reset(seed=2, options={"object_xy": (0.45, -0.05)})
    np.testing.assert_allclose(info["object_xy"], [0.45, -0.05])
    np.testing.assert_allclose(obs["agent_pos"][8:10], [0.45, -0.05])
    plain, _ = env.reset(seed=2)
    np.testing.assert_array_equal(plain["agent_pos"][layout.POSE], obs["agent_pos"][layout.POSE])


# -------------------------------------------------------------------------------- bad actions
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises_naming_the_dimensions(bad):
    env = exact_env()
    env.reset(seed=0)
    before = env.data.qpos.copy()
    action = hold_action(env)
    action[[1, layout.OPENING]] = bad
    with pytest.raises(ValueError, match=r"tip_y\.pos.*opening\.pos"):
        env.step(action)
    np.testing.assert_array_equal(env.data.qpos, before)  # nothing moved


def test_malformed_actions_raise_clear_errors():
    env = exact_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(8,\)"):
        env.step(np.zeros(7))
    zero_quat = hold_action(env)
    zero_quat[layout.QUAT] = 0.0
    with pytest.raises(ValueError, match="zero norm"):
        env.step(zero_quat)


def test_unreachable_target_is_clamped_to_the_workspace_with_a_flag():
    env = exact_env()
    obs, _ = env.reset(seed=0)
    _, _, _, _, info = env.step(hold_action(env))
    assert info["clamped"] is False
    far = hold_action(env)
    far[0] = 1.5  # metres beyond the arm's reach
    for _ in range(100):
        obs, _, terminated, truncated, info = env.step(far)
        assert info["clamped"] is True and not (terminated or truncated)
    assert obs["agent_pos"][0] == pytest.approx(WORKSPACE_HIGH[0], abs=0.01)
    wide = hold_action(env)
    wide[layout.OPENING] = 1.0
    for _ in range(30):
        obs, _, _, _, info = env.step(wide)
        assert info["clamped"] is True
    assert obs["agent_pos"][layout.OPENING] <= OPENING_RANGE[1] + 1e-3


# ---------------------------------------------------------------------------- physics blow-up
@pytest.mark.parametrize(
    "joint, value", [("object_free", np.nan), ("object_free", 1e12), ("wrist_roll", np.inf)]
)
def test_physics_blow_up_ends_the_episode_as_a_failure_and_reset_recovers(
    joint, value, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warnings to ./MUJOCO_LOG.TXT
    env = exact_env(placement="grid")
    fresh, _ = env.reset(seed=5)
    action = hold_action(env)
    for _ in range(3):
        env.step(action)
    env.data.qvel[env.model.joint(joint).dofadr[0]] = value
    obs, reward, terminated, truncated, info = env.step(action)  # must not raise
    assert info["physics_error"] is True and terminated and not truncated
    assert reward == 0.0 and info["is_success"] is False
    assert np.all(np.isfinite(obs["agent_pos"]))

    obs, info = env.reset(seed=5)
    np.testing.assert_array_equal(obs["agent_pos"], fresh["agent_pos"])
    for _ in range(20):
        obs, _, terminated, _, info = env.step(action)
        assert info["physics_error"] is False and not terminated
    np.testing.assert_allclose(obs["agent_pos"][layout.POS], action[layout.POS], atol=2e-3)


# -------------------------------------------------------------------- gymnasium and LeRobot API
def test_gymnasium_env_checker_passes():
    advisory = ("symmetric and normalized", "minimum value is -infinity", "maximum value is infinity")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(ChopsticksEnv(), skip_render_check=True)
    unexpected = [str(w.message) for w in caught if not any(a in str(w.message) for a in advisory)]
    assert unexpected == []


def test_registered_gym_id_and_env_config_build_the_env():
    env = gym.make(GYM_ID, **ChopsticksEnvConfig(task="ball14", render_mode=None).gym_kwargs)
    obs, _ = env.reset(seed=0)
    assert env.unwrapped.task == "ball14" and env.unwrapped.placement == "grid"
    assert obs["agent_pos"].shape == (11,)
    obs, *_ = env.step(env.unwrapped.state[layout.POSE])
    env.close()


def test_episode_is_truncated_at_its_length():
    env = exact_env(episode_length=5)
    env.reset(seed=0)
    results = [env.step(hold_action(env))[2:4] for _ in range(5)]
    assert results == [(False, False)] * 4 + [(False, True)]


def test_rgb_array_rendering_offscreen():
    env = exact_env(render_mode="rgb_array", obs_type="pixels_state", width=64, height=48)
    obs, _ = env.reset(seed=0)
    assert obs["pixels"]["front"].shape == (48, 64, 3) and obs["pixels"]["front"].dtype == np.uint8
    assert obs in env.observation_space
    before = env.render()
    assert before.std() > 0
    for _ in range(30):
        obs, *_ = env.step(hold_action(env) + np.r_[0.0, 0.0, 0.003, np.zeros(5)])
    assert np.any(obs["pixels"]["front"] != before)  # the image follows the arm
    env.close()


def test_render_draws_a_video_frame_every_fps_over_video_fps_steps_and_repeats_it_between():
    env = exact_env(render_mode="rgb_array", width=64, height=48, video_fps=25)  # every 4th step
    env.reset(seed=0)
    frames, images = [], []
    for _ in range(9):
        frames.append(env.render())
        images.append(env.camera_image())
        env.step(hold_action(env) + np.r_[0.0, 0.0, 0.003, np.zeros(5)])
    for step, frame in enumerate(frames):
        np.testing.assert_array_equal(frame, images[step - step % 4])
    assert np.any(frames[4] != frames[0]) and np.any(frames[8] != frames[4])  # the arm moved
    env.reset(seed=0)
    np.testing.assert_array_equal(env.render(), images[0])  # a reset draws anew
    assert exact_env().render() is None  # no render mode, no frame
    env.close()


# -------------------------------------------------------------------------------- determinism
def test_same_seed_same_run_without_actuation_noise():
    a, b = rollout(exact_env(), seed=11, steps=60), rollout(exact_env(), seed=11, steps=60)
    np.testing.assert_array_equal(a, b)
    c = rollout(exact_env(), seed=12, steps=60)
    assert not np.array_equal(a, c)


def test_actuation_noise_is_seeded_per_episode():
    env = ChopsticksEnv(model_error=0.0, actuation_noise=2e-4)
    first = rollout(env, seed=11, steps=60)
    rollout(env, seed=3, steps=10)  # another episode in between changes nothing
    np.testing.assert_array_equal(rollout(env, seed=11, steps=60), first)
    noiseless = rollout(exact_env(), seed=11, steps=60)
    np.testing.assert_array_equal(first[0], noiseless[0])
    assert 0 < np.abs(first - noiseless).max() < 5e-3  # the noise acts, by a small amount


def test_invalid_constructor_arguments():
    for kwargs, field in [
        ({"task": "sphere"}, "task"),
        ({"placement": "line"}, "placement"),
        ({"obs_type": "pixels"}, "obs_type"),
        ({"render_mode": "human"}, "render_mode"),
        ({"actuation_noise": -1.0}, "actuation_noise"),
        ({"model_error": -1.0}, "model_error"),
        ({"video_fps": 30}, "video_fps"),
    ]:
        with pytest.raises(ValueError, match=field):
            ChopsticksEnv(**kwargs)


@pytest.mark.parametrize(
    ("field", "value", "allowed"),
    [
        ("task", "nonexistent", "cube, ball20, ball14"),
        ("placement", "bogus", "random, grid"),
        ("obs_type", "rgb", "state"),
    ],
)
def test_env_config_refuses_unknown_values_naming_the_field(field, value, allowed):
    with pytest.raises(ValueError, match=f"env.{field} must be one of {allowed}.*got '{value}'"):
        ChopsticksEnvConfig(**{field: value})


def test_env_config_names_the_camera_like_the_datasets():
    from lerobot.envs import env_to_policy_features

    from lerobot_chopsticks.envs import ChopsticksEnvConfig

    features = env_to_policy_features(ChopsticksEnvConfig(obs_type="pixels_state", camera="front"))
    assert set(features) == {
        "action",
        "observation.state",
        "observation.environment_state",
        "observation.images.front",
    }
    assert tuple(features["observation.state"].shape) == (11,)


@pytest.mark.parametrize(("obs_type", "camera_shape"), [("state", None), ("pixels_state", (240, 320, 3))])
def test_env_gives_a_policy_every_input_of_the_datasets(obs_type, camera_shape):
    """A policy trained on a dataset (its input features) evaluates in the env with no extra flag."""
    from lerobot.envs import env_to_policy_features
    from lerobot.utils.feature_utils import dataset_to_policy_features

    from lerobot_chopsticks.data.features import dataset_features
    from lerobot_chopsticks.envs import ChopsticksEnvConfig

    from_env = env_to_policy_features(ChopsticksEnvConfig(obs_type=obs_type))
    from_dataset = dataset_to_policy_features(dataset_features(camera_shape))
    assert from_env == from_dataset
