"""Pinocchio FK/IK of the chopsticks' tip against MuJoCo, and the seeded kinematic model error."""

import inspect

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from lerobot_chopsticks.sim.env import ChopsticksEnv, orientation_quat
from lerobot_chopsticks.sim.kinematics import Kinematics
from lerobot_chopsticks.sim.scene import ROBOT_XML

# Joint configuration with the tip above the plate's centre, pointing down-forward.
NEAR_PLATE_Q = np.array([0.0, -1.56, 2.22, 0.04, 0.0, 0.3])


def random_configurations(kin: Kinematics, n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(kin.lower, kin.upper, size=(n, 6))


def plate_targets(n: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Tip poses over the plate, in the orientations the expert uses (heading, pitch, roll ranges)."""
    rng = np.random.default_rng(seed)
    targets = []
    for _ in range(n):
        position = np.array([rng.uniform(0.4, 0.6), rng.uniform(-0.1, 0.1), rng.uniform(0.005, 0.12)])
        yaw = np.arctan2(position[1], position[0]) + rng.uniform(-0.25, 0.25)
        targets.append((position, orientation_quat(yaw, rng.uniform(0.55, 0.75), rng.uniform(0.05, 0.25))))
    return targets


def test_fk_matches_mujoco_tip_site_without_model_error():
    kin = Kinematics(model_error=0.0)
    model = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    data = mujoco.MjData(model)
    site = data.site("tip")
    rng = np.random.default_rng(1)
    for q in random_configurations(kin, 50):
        data.qpos[:6] = q
        data.qpos[6] = rng.uniform(0.0, 0.4)  # the opening hinge does not move the bottom tip
        mujoco.mj_kinematics(model, data)
        placement = kin.tip_transform(q)
        np.testing.assert_allclose(placement.translation, site.xpos, atol=1e-4)  # sub-millimetre
        np.testing.assert_allclose(placement.rotation, site.xmat.reshape(3, 3), atol=1e-6)


def test_tip_pose_is_position_and_unit_quaternion_of_the_transform():
    kin = Kinematics()
    q = NEAR_PLATE_Q
    pose = kin.tip_pose(q)
    placement = kin.tip_transform(q)
    np.testing.assert_allclose(pose[:3], placement.translation)
    assert np.linalg.norm(pose[3:]) == pytest.approx(1.0)
    rotation = pin.Quaternion(*pose[3:]).matrix()  # Pinocchio's (w, x, y, z) constructor
    np.testing.assert_allclose(rotation, placement.rotation, atol=1e-12)


def test_ik_cold_solves_reach_targets_over_the_plate():
    kin = Kinematics()
    for position, quat in plate_targets(40):
        q, residual = kin.solve_ik(position, quat, NEAR_PLATE_Q, max_iters=100)
        assert residual < 1e-5
        reached = kin.tip_transform(q)
        np.testing.assert_allclose(reached.translation, position, atol=1e-5)
        target_rotation = pin.Quaternion(*quat).normalized().matrix()
        assert np.linalg.norm(pin.log3(target_rotation @ reached.rotation.T)) < 1e-4


def test_ik_small_steps_as_in_control_converge_from_the_measured_joints():
    """Control warm-starts at the measured joints; one 10 ms step moves the target by millimetres."""
    kin = Kinematics(model_error=1.0, seed=3)  # the controller solves with the erroneous model
    rng = np.random.default_rng(2)
    for _ in range(40):
        q_true = np.clip(NEAR_PLATE_Q + rng.normal(0.0, 0.3, 6), kin.lower, kin.upper)
        pose = kin.tip_pose(q_true)
        q, residual = kin.solve_ik(pose[:3], pose[3:], q_true + rng.normal(0.0, 0.01, 6))
        assert residual < 1e-5
        np.testing.assert_allclose(kin.tip_pose(q)[:3], pose[:3], atol=1e-5)


def test_ik_respects_joint_limits_for_unreachable_targets_and_bad_starts():
    kin = Kinematics()
    unreachable = [np.array([2.0, 0.0, 0.1]), np.array([0.0, 0.0, -1.0]), np.array([-0.5, 0.6, 1.5])]
    starts = [NEAR_PLATE_Q, kin.upper + 1.0, kin.lower - 1.0]
    for position in unreachable:
        for q_init in starts:
            q, residual = kin.solve_ik(position, np.array([1.0, 0.0, 0.0, 0.0]), q_init)
            assert np.all(q >= kin.lower) and np.all(q <= kin.upper)
            assert residual > 0.1  # reported, not hidden: the target is metres away
    assert np.any(q == kin.lower) or np.any(q == kin.upper)  # pushed against a limit


def test_model_error_off_is_the_nominal_model_and_on_is_seeded():
    nominal = Kinematics()
    qs = random_configurations(nominal, 20)
    off = Kinematics(model_error=0.0, seed=7)
    same_a, same_b, other = Kinematics(1.0, seed=4), Kinematics(1.0, seed=4), Kinematics(1.0, seed=5)
    for q in qs:
        np.testing.assert_array_equal(off.tip_pose(q), nominal.tip_pose(q))
        np.testing.assert_array_equal(same_a.tip_pose(q), same_b.tip_pose(q))
        assert np.linalg.norm(same_a.tip_pose(q)[:3] - other.tip_pose(q)[:3]) > 1e-4
    with pytest.raises(ValueError, match="model_error"):
        Kinematics(model_error=-0.1)


def test_model_error_gives_millimetre_tip_error_over_the_plate():
    nominal = Kinematics()
    qs = [nominal.solve_ik(p, quat, NEAR_PLATE_Q, max_iters=100)[0] for p, quat in plate_targets(30)]
    means = []
    for seed in range(5):
        erroneous = Kinematics(model_error=1.0, seed=seed)
        errors = [np.linalg.norm(erroneous.tip_pose(q)[:3] - nominal.tip_pose(q)[:3]) for q in qs]
        means.append(np.mean(errors))
    assert min(means) > 0.5e-3 and max(means) < 10e-3  # millimetres, as in the paper
    doubled = Kinematics(model_error=2.0, seed=0)
    error2 = np.mean([np.linalg.norm(doubled.tip_pose(q)[:3] - nominal.tip_pose(q)[:3]) for q in qs])
    assert error2 == pytest.approx(2 * means[0], rel=0.15)  # model_error scales the perturbation


def test_env_has_the_model_error_on_by_default():
    assert inspect.signature(ChopsticksEnv).parameters["model_error"].default == 1.0
    env = ChopsticksEnv()
    env.reset(seed=0)
    believed_tip = env.state[:3]
    true_tip = env.data.site("tip").xpos
    assert 0.5e-3 < np.linalg.norm(believed_tip - true_tip) < 10e-3

    exact = ChopsticksEnv(model_error=0.0)
    exact.reset(seed=0)
    np.testing.assert_allclose(exact.state[:3], exact.data.site("tip").xpos, atol=1e-9)
