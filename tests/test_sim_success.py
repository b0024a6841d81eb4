"""The success detector: lifted >= 3 cm, touching both sticks, for 1 s without a break.

The scenes are made by setting the arm's joints and the object's free joint directly, then
commanding the arm like a policy would: held in the air; held, then dropped; squeezed on the
plate and dragged along it; flung into the air with no stick touching it; kept in the air
against one stick only.
"""

import mujoco
import numpy as np
import pytest

from lerobot_chopsticks import layout
from lerobot_chopsticks.layout import ARM_JOINTS
from lerobot_chopsticks.sim.env import FPS, HOLD_TIME, LIFT_HEIGHT, ChopsticksEnv, orientation_quat
from lerobot_chopsticks.sim.expert import SQUEEZE
from lerobot_chopsticks.sim.scene import sticks

HOLD_STEPS = round(HOLD_TIME * FPS)
GRASP_QUAT = orientation_quat(0.0, 0.65, 0.15)  # sticks pointing down-forward, as the expert holds them


def grasp_geometry(env: ChopsticksEnv) -> tuple[np.ndarray, float]:
    """Object centre in the chopsticks frame when touching the bottom stick near its tip, and
    the opening at which the top stick touches it there."""
    r, stick = env.object.half_size, sticks()
    back = 0.3 * r + 0.0015
    contact = 2 * (r + stick.radius) / (stick.length - back)
    return np.array([-back, r + stick.radius, 0.0]), contact


def set_grasp(env: ChopsticksEnv, object_pos: np.ndarray) -> float:
    """Put the arm around ``object_pos`` with the sticks about to close on it; return the opening
    target that squeezes it. Uses the exact model (the env's model_error must be 0)."""
    rel, contact = grasp_geometry(env)
    rotation = np.empty(9)
    mujoco.mju_quat2Mat(rotation, GRASP_QUAT)
    tip = object_pos - rotation.reshape(3, 3) @ rel
    q, residual = env.kinematics.solve_ik(tip, GRASP_QUAT, env.arm_q, max_iters=200)
    assert residual < 1e-5
    data, obj = env.data, env.model.joint("object_free")
    data.qpos[env.model.joint("opening").qposadr[0]] = contact + 0.003
    data.qpos[[env.model.joint(j).qposadr[0] for j in ARM_JOINTS]] = q
    data.qpos[obj.qposadr[0] : obj.qposadr[0] + 3] = object_pos
    data.qpos[obj.qposadr[0] + 3 : obj.qposadr[0] + 7] = GRASP_QUAT  # cube faces along the sticks
    data.qvel[:] = 0.0
    data.ctrl[:6] = q
    mujoco.mj_forward(env.model, data)
    return contact - SQUEEZE


def touching_sticks(env: ChopsticksEnv) -> set[str]:
    """Names of the stick geoms in contact with the object now."""
    names = set()
    for contact in env.data.contact[: env.data.ncon]:
        geoms = {env.model.geom(int(contact.geom1)).name, env.model.geom(int(contact.geom2)).name}
        if "object" in geoms:
            names |= {g for g in geoms - {"object"} if g.startswith(("top", "bottom"))}
    return names


def lifted(env: ChopsticksEnv) -> bool:
    return env.object_pos[2] - (env.plate.top + env.object.half_size) >= LIFT_HEIGHT


def make_env(task: str) -> ChopsticksEnv:
    env = ChopsticksEnv(task=task, placement="grid", model_error=0.0, actuation_noise=0.0)
    env.reset(seed=12)
    return env


@pytest.mark.parametrize("task", ["cube", "ball14"])
def test_held_between_the_sticks_and_lifted_for_one_second_succeeds(task):
    env = make_env(task)
    squeeze = set_grasp(env, np.array([0.5, 0.0, 0.08]))
    action = np.r_[env.state[layout.POS], env.state[layout.QUAT], squeeze]
    for step in range(1, HOLD_STEPS + 1):
        _, reward, terminated, truncated, info = env.step(action)
        assert lifted(env) and touching_sticks(env) & {"top_front", "top_rear"}
        assert info["held_time"] == pytest.approx(step / FPS)
        assert info["is_success"] is (step == HOLD_STEPS) and terminated is (step == HOLD_STEPS)
        assert reward == float(step == HOLD_STEPS) and not truncated


def test_touched_then_dropped_does_not_succeed():
    env = make_env("cube")
    squeeze = set_grasp(env, np.array([0.5, 0.0, 0.08]))
    action = np.r_[env.state[layout.POS], env.state[layout.QUAT], squeeze]
    for _ in range(HOLD_STEPS // 2):
        _, _, _, _, info = env.step(action)
    assert info["held_time"] == pytest.approx(HOLD_TIME / 2)
    action[layout.OPENING] = 0.4  # let go
    for _ in range(2 * HOLD_STEPS):
        _, _, terminated, _, info = env.step(action)
        assert not info["is_success"] and not terminated
    assert info["held_time"] == 0.0
    assert env.object_pos[2] < env.plate.top + 0.02  # it fell back down


def test_squeezed_and_pushed_along_the_plate_does_not_succeed():
    env = make_env("cube")
    start = np.array([0.45, 0.0, env.plate.top + env.object.half_size])
    squeeze = set_grasp(env, start)
    action = np.r_[env.state[layout.POS], env.state[layout.QUAT], squeeze]
    both = 0
    for _ in range(2 * HOLD_STEPS):
        action[0] += 0.0005  # 5 cm/s away from the robot, at the same height
        _, _, terminated, _, info = env.step(action)
        sticks = touching_sticks(env)
        both += any(s.startswith("top") for s in sticks) and any(s.startswith("bottom") for s in sticks)
        assert not info["is_success"] and not terminated and info["held_time"] == 0.0
    assert both > HOLD_STEPS  # held between both sticks all along ...
    assert env.object_pos[0] - start[0] > 0.05  # ... and dragged 5+ cm along the plate


def test_flung_into_the_air_without_both_sticks_does_not_succeed():
    env = make_env("ball20")
    env.reset(seed=0, options={"object_xy": (0.58, 0.08)})  # a plate corner, away from the sticks
    obj = env.model.joint("object_free")
    env.data.qvel[obj.dofadr[0] + 2] = 7.0  # m/s upwards: ~1.4 s above the lift height
    action = env.state[layout.POSE].copy()
    airborne = 0
    for _ in range(2 * HOLD_STEPS):
        _, _, terminated, _, info = env.step(action)
        airborne += lifted(env)
        assert not info["is_success"] and not terminated and info["held_time"] == 0.0
        assert not touching_sticks(env)
    assert airborne > 1.2 * HOLD_STEPS  # in the air longer than the hold time


def test_lifted_against_one_stick_only_does_not_succeed():
    """Kept pressed against the bottom stick in the air (set every step), the top stick wide open."""
    env = make_env("ball20")
    set_grasp(env, np.array([0.5, 0.0, 0.08]))
    action = env.state[layout.POSE].copy()
    action[layout.OPENING] = 0.4
    rel, _ = grasp_geometry(env)
    rel[1] -= 0.0003  # 0.3 mm into the bottom stick
    obj = env.model.joint("object_free")
    one_stick = 0
    for _ in range(2 * HOLD_STEPS):
        tip, rotation = env.data.site("tip").xpos, env.data.site("tip").xmat.reshape(3, 3)
        env.data.qpos[obj.qposadr[0] : obj.qposadr[0] + 3] = tip + rotation @ rel
        env.data.qvel[obj.dofadr[0] : obj.dofadr[0] + 6] = 0.0
        _, _, terminated, _, info = env.step(action)
        sticks = touching_sticks(env)
        one_stick += lifted(env) and bool(sticks) and all(s.startswith("bottom") for s in sticks)
        assert not info["is_success"] and not terminated and info["held_time"] == 0.0
    assert one_stick > 1.5 * HOLD_STEPS
