"""The scripted expert (sim/expert.py) and its LeRobot policy wrapper ``chopsticks_expert``."""

import numpy as np
import pytest
import torch
from lerobot.utils.constants import OBS_STATE

from lerobot_chopsticks import layout
from lerobot_chopsticks.objects import OBJECTS
from lerobot_chopsticks.policies.chopsticks_expert.configuration_chopsticks_expert import (
    ChopsticksExpertConfig,
)
from lerobot_chopsticks.policies.chopsticks_expert.modeling_chopsticks_expert import ChopsticksExpertPolicy
from lerobot_chopsticks.sim.env import OPENING_RANGE, ChopsticksEnv
from lerobot_chopsticks.sim.expert import LOOKAHEAD, ScriptedExpert, Style

PHASES = ["approach", "descend", "close", "lift"]


def run_episode(env: ChopsticksEnv, expert: ScriptedExpert, seed: int, max_steps: int = 800):
    """(states, actions, phases, last info) of one expert episode."""
    obs, info = env.reset(seed=seed)
    states, actions, phases = [], [], []
    for _ in range(max_steps):
        action = expert.act(obs["agent_pos"])
        states.append(obs["agent_pos"])
        actions.append(action)
        phases.append(expert.phase)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return np.array(states), np.array(actions), phases, info


def first_visits(phases: list[str]) -> list[str]:
    return list(dict.fromkeys(phases))


@pytest.mark.parametrize("cell, style_seed", [(0, None), (18, 18)])
def test_expert_picks_up_the_cube_with_the_model_error_on(cell, style_seed):
    env = ChopsticksEnv(task="cube", placement="grid")  # default model error and actuation noise
    expert = ScriptedExpert("cube", seed=style_seed)
    _, _, phases, info = run_episode(env, expert, seed=cell)
    assert info["is_success"] and not info["physics_error"]
    assert len(phases) < 700  # ~400-500 steps: 4-5 s at 100 Hz
    assert first_visits(phases) == PHASES


def test_actions_are_valid_bounded_targets():
    env = ChopsticksEnv(task="ball20", placement="grid")
    expert = ScriptedExpert("ball20", seed=5)
    states, actions, _, _ = run_episode(env, expert, seed=7, max_steps=300)
    assert actions.shape == (len(states), layout.ACTION_DIM) and np.all(np.isfinite(actions))
    np.testing.assert_allclose(np.linalg.norm(actions[:, layout.QUAT], axis=1), 1.0)
    assert np.all(actions[:, layout.QUAT][:, 0] >= 0)
    assert np.all(
        (actions[:, layout.OPENING] >= OPENING_RANGE[0]) & (actions[:, layout.OPENING] <= OPENING_RANGE[1])
    )
    steps = np.linalg.norm(actions[:, layout.POS] - states[:, layout.POS], axis=1)
    assert steps.max() <= expert.style.speed * LOOKAHEAD + 1e-9  # targets lead the tip by a bounded step


def test_expert_is_deterministic_given_its_seed_and_states():
    env = ChopsticksEnv(task="cube", placement="grid")
    states, actions, _, _ = run_episode(env, ScriptedExpert("cube", seed=3), seed=4, max_steps=250)
    replay = ScriptedExpert("cube", seed=99)
    replay.reset(3)
    np.testing.assert_array_equal(np.array([replay.act(s) for s in states]), actions)


def test_styles_vary_with_the_seed_within_their_ranges():
    styles = [ScriptedExpert("cube", seed=seed).style for seed in range(50)]
    assert len({s.speed for s in styles}) == 50
    assert all(0.06 <= s.speed <= 0.11 and abs(s.yaw_offset) <= 0.25 for s in styles)
    assert any(s.pause_steps > 0 for s in styles) and any(s.pause_steps == 0 for s in styles)
    assert ScriptedExpert("cube", seed=None).style == Style()
    assert ScriptedExpert("cube", seed=1).style == ScriptedExpert("ball14", seed=1).style


def test_styles_are_independent_of_the_placement_of_the_same_seed():
    # env.reset(seed=s) and expert.reset(s) are called with the same seed by the collector; with one
    # random stream the heading offset was an exact linear function of the object's y.
    env, expert = ChopsticksEnv(task="cube"), ScriptedExpert("cube")
    rows = []
    for seed in range(200):
        obs, _ = env.reset(seed=seed)
        expert.reset(seed)
        rows.append([*obs["agent_pos"][8:10], expert.style.speed, expert.style.yaw_offset])
    corr = np.corrcoef(np.array(rows).T)
    assert abs(corr[0, 2]) < 0.25 and abs(corr[1, 3]) < 0.25  # x vs speed, y vs heading offset


def test_dropped_object_sends_the_expert_back_to_approach():
    env = ChopsticksEnv(task="cube", placement="grid", model_error=0.0, actuation_noise=0.0)
    expert = ScriptedExpert("cube", seed=None)
    obs, _ = env.reset(seed=12)
    for _ in range(600):
        obs, *_ = env.step(expert.act(obs["agent_pos"]))
        if expert.phase == "lift":
            break
    assert expert.phase == "lift"
    obs, *_ = env.step(expert.act(obs["agent_pos"]))
    state = obs["agent_pos"].copy()
    state[layout.OBJECT] = [0.42, 0.07, env.plate.top + env.object.half_size]  # it fell, elsewhere
    action = expert.act(state)
    assert expert.phase == "approach"
    assert action[layout.OPENING] > state[layout.OPENING]  # opens again
    to_object = state[layout.OBJECT][:2] - state[layout.POS][:2]
    assert np.dot(action[layout.POS][:2] - state[layout.POS][:2], to_object) > 0


def test_unknown_task_is_rejected():
    with pytest.raises(ValueError, match="unknown task 'ball30'"):
        ScriptedExpert("ball30")


# ------------------------------------------------------------------------ chopsticks_expert policy
def test_policy_acts_as_the_mean_style_expert_per_batch_row():
    env = ChopsticksEnv(task="cube", placement="grid")
    states = np.stack([env.reset(seed=seed)[0]["agent_pos"] for seed in (0, 24)])
    policy = ChopsticksExpertPolicy(ChopsticksExpertConfig())
    batch = {
        OBS_STATE: torch.from_numpy(states).float(),
        "task": [OBJECTS["cube"].task, OBJECTS["ball14"].task],
    }
    actions = policy.select_action(batch)
    assert actions.shape == (2, layout.ACTION_DIM) and actions.dtype == torch.float32
    expected = [
        ScriptedExpert(task, seed=None).act(s)
        for task, s in zip(["cube", "ball14"], batch[OBS_STATE].double().numpy(), strict=True)
    ]
    np.testing.assert_allclose(actions.numpy(), np.stack(expected), atol=1e-6)
    assert policy.predict_action_chunk(batch).shape == (2, 1, layout.ACTION_DIM)
    with pytest.raises(NotImplementedError):
        policy.forward(batch)


def test_policy_task_comes_from_the_config_or_a_known_description():
    states = torch.zeros(1, layout.STATE_DIM, dtype=torch.float32)
    states[0, layout.QUAT.start] = 1.0
    states[0, layout.OBJECT] = torch.tensor([0.5, 0.0, 0.01])
    policy = ChopsticksExpertPolicy(ChopsticksExpertConfig(task="ball20"))
    policy.select_action({OBS_STATE: states})  # no task strings needed
    assert policy._experts[0].object == OBJECTS["ball20"]
    unconfigured = ChopsticksExpertPolicy(ChopsticksExpertConfig())
    with pytest.raises(ValueError, match="task"):
        unconfigured.select_action({OBS_STATE: states})
    with pytest.raises(ValueError, match="unknown task description"):
        unconfigured.select_action({OBS_STATE: states, "task": ["pick up a spoon"]})
