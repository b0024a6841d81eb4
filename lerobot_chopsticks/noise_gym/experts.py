"""Analytic experts for standard gymnasium MuJoCo tasks, acting from the observation alone.

Extra tasks beside the paper's (whose experts are the CS285 policies, ``cs285.py``): here the
demonstrators are written out, LQR on a linearisation taken from MuJoCo itself for the
pendulums, inverse kinematics plus joint PD for Reacher. Every expert maps a batch of
observations (N, obs_dim) to a batch of actions (N, act_dim) inside the action bounds.

Pusher-v5 has no expert: only the three wrist capsules collide, and for objects near the arm's
base the pose behind the object (fork level with the table, facing the goal) is outside the
arm's joint limits, so a scripted push fails on many seeds; it would need an RL or MPC expert.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import mujoco
import numpy as np
from scipy.linalg import solve_discrete_are

Expert = Callable[[np.ndarray], np.ndarray]


def linearize_env_step(env_id: str, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of one env step (``frame_skip`` MuJoCo steps, control held) about qpos = qvel = 0.

    Central finite differences through ``mujoco.mj_step`` on the env's own model (the
    pendulums integrate with RK4, which ``mjd_transitionFD`` does not support). The state is
    MuJoCo's (qpos, qvel), which for the hinge/slide joints of these tasks is a flat vector.
    """
    env = gym.make(env_id).unwrapped
    model, frame_skip = env.model, env.frame_skip
    env.close()
    data = mujoco.MjData(model)
    nq, nu = model.nq, model.nu

    def step(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:], data.ctrl[:] = x[:nq], x[nq:], u
        mujoco.mj_step(model, data, nstep=frame_skip)
        return np.concatenate([data.qpos, data.qvel])

    x0, u0 = np.zeros(nq + model.nv), np.zeros(nu)
    A = np.stack([(step(x0 + d, u0) - step(x0 - d, u0)) / (2 * eps) for d in eps * np.eye(len(x0))], axis=1)
    B = np.stack([(step(x0, u0 + d) - step(x0, u0 - d)) / (2 * eps) for d in eps * np.eye(nu)], axis=1)
    return A, B


class LQRExpert:
    """u = clip(-K x) with K the discrete LQR gain of the env step linearised at the upright pose."""

    def __init__(
        self, env_id: str, q_diag: np.ndarray, r: float, to_state: Callable[[np.ndarray], np.ndarray]
    ):
        A, B = linearize_env_step(env_id)
        Q, R = np.diag(q_diag), r * np.eye(B.shape[1])
        P = solve_discrete_are(A, B, Q, R)
        self.gain = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        self.to_state = to_state
        env = gym.make(env_id)
        self.low, self.high = (
            env.action_space.low.astype(np.float64),
            env.action_space.high.astype(np.float64),
        )
        env.close()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(-self.to_state(obs) @ self.gain.T, self.low, self.high)


def _inverted_pendulum_state(obs: np.ndarray) -> np.ndarray:
    return obs[:, :4]  # (cart x, pole angle, their velocities)


def _double_pendulum_state(obs: np.ndarray) -> np.ndarray:
    # obs: x, sin(q1), sin(q2), cos(q1), cos(q2), qvel (3, clipped to +-10), constraint force
    angles = np.arctan2(obs[:, 1:3], obs[:, 3:5])
    return np.concatenate([obs[:, :1], angles, obs[:, 5:8]], axis=1)


class ReacherExpert:
    """Two-link inverse kinematics to the target, then joint-space PD.

    The elbow branch on the side of the current elbow angle is chosen, so the arm never swings
    through a far solution; the base joint is unbounded, hence the wrapped error. The gains
    come from a grid search on env seeds 1000-1029 (mean return -3.98 there), which neither
    the demonstrations nor the evaluation episodes use.
    """

    # link lengths: body0 -> body1 0.1, body1 -> fingertip 0.11 (reacher.xml)
    l1, l2 = 0.1, 0.11

    def __init__(self, kp: float = 0.25, kd: float = 0.05):
        self.kp, self.kd = kp, kd

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        q = np.arctan2(obs[:, 2:4], obs[:, 0:2])
        qd = obs[:, 6:8]
        x, y = obs[:, 4], obs[:, 5]
        c2 = np.clip((x**2 + y**2 - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2), -1.0, 1.0)
        q2 = np.arccos(c2) * np.where(q[:, 1] >= 0, 1.0, -1.0)
        q1 = np.arctan2(y, x) - np.arctan2(self.l2 * np.sin(q2), self.l1 + self.l2 * np.cos(q2))
        err = np.stack([q1, q2], axis=1) - q
        err = (err + np.pi) % (2 * np.pi) - np.pi
        return np.clip(self.kp * err - self.kd * qd, -1.0, 1.0)


EXPERTS: dict[str, Callable[[], Expert]] = {
    "InvertedPendulum-v5": lambda: LQRExpert(
        "InvertedPendulum-v5",
        q_diag=np.array([1.0, 10.0, 0.1, 0.1]),
        r=0.1,
        to_state=_inverted_pendulum_state,
    ),
    "InvertedDoublePendulum-v5": lambda: LQRExpert(
        "InvertedDoublePendulum-v5",
        q_diag=np.array([1.0, 10.0, 10.0, 0.1, 0.1, 0.1]),
        r=1.0,
        to_state=_double_pendulum_state,
    ),
    "Reacher-v5": ReacherExpert,
}
