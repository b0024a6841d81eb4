"""The robot's kinematic model (Pinocchio, built from the same MJCF as the simulation) and IK.

``model_error`` reproduces the paper's setting (Sec. III-A): the model the controller and the
state estimate use is off from the real robot by millimetres at the tip. Seeded perturbations
of every arm joint's placement and of the chopsticks' mounting give the believed model; the
simulated robot keeps the nominal one. ``model_error = 0`` makes both the same.
"""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from lerobot_chopsticks import layout
from lerobot_chopsticks.layout import ARM_JOINTS, OPENING_JOINT, OPENING_RANGE, WORKSPACE_HIGH, WORKSPACE_LOW
from lerobot_chopsticks.sim.scene import ROBOT_XML

# Perturbation scale at model_error = 1: per joint placement and at the stick mounting. Gives
# a tip error of a few mm over the workspace (measured by benchmarks/bench_sim.py).
TRANSLATION_STD = 0.0008  # m
ROTATION_STD = 0.0015  # rad
ORIENTATION_WEIGHT = 0.2  # m per rad: how IK trades orientation error against position error
_EYE6 = np.eye(6)


@cache
def _nominal_model(mjcf: str) -> pin.Model:
    """Pinocchio model of an MJCF of the robot with a "tip" frame at the MJCF site of that name."""
    model = pin.buildModelFromMJCF(mjcf)
    mj = mujoco.MjModel.from_xml_path(mjcf)
    sid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, "tip")
    if sid < 0:
        raise ValueError(f"{mjcf}: no site named 'tip' (the chopsticks' tip frame)")
    body = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_BODY, mj.site_bodyid[sid])
    parent = model.frames[model.getFrameId(body)]
    site = pin.SE3(pin.Quaternion(*mj.site_quat[sid]).matrix(), mj.site_pos[sid].copy())
    model.addFrame(
        pin.Frame("tip", parent.parentJoint, model.getFrameId(body), parent.placement * site, pin.OP_FRAME)
    )
    if tuple(model.names[1:]) != (*ARM_JOINTS, OPENING_JOINT):
        raise ValueError(
            f"{mjcf}: the joints must be {[*ARM_JOINTS, OPENING_JOINT]} in this order, got {list(model.names[1:])}"
        )
    return model


def _perturb(placement: pin.SE3, rng: np.random.Generator, scale: float) -> pin.SE3:
    delta = pin.SE3(
        pin.exp3(rng.normal(0.0, ROTATION_STD * scale, 3)), rng.normal(0.0, TRANSLATION_STD * scale, 3)
    )
    return placement * delta


class Kinematics:
    """Forward and inverse kinematics of the chopsticks' tip frame, for the 6 arm joints.

    Configurations ``q`` are the 6 arm joint angles (the opening hinge does not move the tip).
    ``mjcf``: the robot's description (the simulated robot's by default; a real arm's own).
    """

    def __init__(self, model_error: float = 0.0, seed: int = 0, mjcf: Path | str = ROBOT_XML):
        if model_error < 0:
            raise ValueError(f"model_error must be >= 0, got {model_error}")
        self.model = _nominal_model(str(mjcf)).copy()
        if model_error > 0:
            rng = np.random.default_rng(seed)
            for j in range(1, len(ARM_JOINTS) + 1):
                self.model.jointPlacements[j] = _perturb(self.model.jointPlacements[j], rng, model_error)
            tip = self.model.frames[self.model.getFrameId("tip")]
            tip.placement = _perturb(tip.placement, rng, model_error)
        self.data = self.model.createData()
        self.tip_id = self.model.getFrameId("tip")
        self.lower = self.model.lowerPositionLimit[:6].copy()
        self.upper = self.model.upperPositionLimit[:6].copy()
        self.opening_limits = (
            float(self.model.lowerPositionLimit[6]),
            float(self.model.upperPositionLimit[6]),
        )
        self._q = np.zeros(self.model.nq)  # the full configuration (arm + opening), reused per call
        self._err = np.empty(6)

    def tip_transform(self, q: np.ndarray) -> pin.SE3:
        self._q[:6] = q
        pin.forwardKinematics(self.model, self.data, self._q)
        return pin.updateFramePlacement(self.model, self.data, self.tip_id)  # data.oMf[tip_id]

    def tip_pose(self, q: np.ndarray) -> np.ndarray:
        """The 7-D tip pose [x, y, z, qw, qx, qy, qz] (quaternion not canonicalised)."""
        placement = self.tip_transform(q)
        x, y, z, w = pin.Quaternion(placement.rotation).coeffs()
        pose = np.empty(7)
        pose[:3] = placement.translation
        pose[3:] = w, x, y, z
        return pose

    def solve_ik(
        self,
        position: np.ndarray,
        quat_wxyz: np.ndarray,
        q_init: np.ndarray,
        max_iters: int = 20,
        tol: float = 1e-5,
        damping: float = 1e-3,
    ) -> tuple[np.ndarray, float]:
        """Damped-least-squares IK from ``q_init``, clamped to the joint limits.

        Returns ``(q, residual)``; the residual is the norm of [position error (m),
        ORIENTATION_WEIGHT * rotation error (rad)] at the returned ``q``.

        Runs at every env step, so the loop avoids NumPy's wrappers where an equivalent
        call computes the same floats (``sqrt(e.dot(e))`` is what ``np.linalg.norm`` does,
        ``minimum(upper, maximum(lower, q))`` what ``np.clip`` does; ``damping > 0`` keeps the
        normal matrix positive definite, so ``np.linalg.solve`` cannot meet a singular one).
        The recorded trajectories of ``tests/test_sim_trajectories.py`` check this bit for bit.
        """
        if not damping > 0:
            raise ValueError(f"damping must be > 0, got {damping}")
        model, data, tip = self.model, self.data, self.tip_id
        lower, upper = self.lower, self.upper
        w, x, y, z = quat_wxyz
        target_rot = pin.Quaternion(w, x, y, z).normalized().matrix()
        q = np.minimum(upper, np.maximum(lower, np.asarray(q_init, dtype=np.float64)))
        regulariser = damping**2 * _EYE6
        full, err = self._q, self._err
        residual = math.inf
        for iteration in range(max_iters + 1):
            full[:6] = q
            pin.computeJointJacobians(model, data, full)
            current = pin.updateFramePlacement(model, data, tip)
            np.subtract(position, current.translation, out=err[:3])
            np.multiply(pin.log3(target_rot @ current.rotation.T), ORIENTATION_WEIGHT, out=err[3:])
            residual = math.sqrt(err.dot(err))
            if residual < tol or iteration == max_iters:
                break
            jac = pin.getFrameJacobian(model, data, tip, pin.LOCAL_WORLD_ALIGNED)[:, :6]
            jac[3:] *= ORIENTATION_WEIGHT
            normal = jac @ jac.T
            normal += regulariser
            q = q + jac.T @ np.linalg.solve(normal, err)
            np.minimum(upper, np.maximum(lower, q, out=q), out=q)
        return q, residual

    def joint_targets(self, action: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, float, bool, float]:
        """The joint targets of a target pose ``action`` (8,) from the arm at ``q``: the position
        clamped to the workspace, the opening to its range, then IK from ``q``.

        Returns ``(q_target (6,), opening, clamped, ik_residual)``; both backends (the simulation
        and the hardware) command their joints with it.
        """
        target = action[layout.POS]
        position = np.minimum(WORKSPACE_HIGH, np.maximum(WORKSPACE_LOW, target))
        low, high = OPENING_RANGE
        opening = min(high, max(low, float(action[layout.OPENING])))
        clamped = bool((position != target).any() or opening != action[layout.OPENING])
        q_target, ik_residual = self.solve_ik(position, action[layout.QUAT], q)
        return q_target, opening, clamped, ik_residual

    def state(self, q: np.ndarray, opening: float, object_position: np.ndarray) -> np.ndarray:
        """The 11-D state of the arm at ``q`` (6,): the tip pose by this model (its quaternion with
        w >= 0), the opening and the object's position."""
        state = np.empty(layout.STATE_DIM)
        state[:7] = self.tip_pose(q)
        state[layout.OPENING] = opening
        state[layout.OBJECT] = object_position
        state[layout.QUAT] = layout.canonicalize_quat(state[layout.QUAT])
        return state
