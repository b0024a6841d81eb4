"""The MJCF (sim/assets) is the robot's only description: the values Python uses agree with the compiled model.

Python reads the stick geometry, the physics step, the plate and the home keyframe from the
compiled model; these tests pin what it reads to the XML's numbers, and check the values that are
still written twice (each actuator's ctrlrange beside its joint's range; the control rate beside
the timestep; the home keyframe beside layout's home pose).
"""

import mujoco
import numpy as np
import pytest

from lerobot_chopsticks import layout
from lerobot_chopsticks.layout import ARM_JOINTS, OPENING_JOINT
from lerobot_chopsticks.objects import OBJECTS
from lerobot_chopsticks.sim.env import ChopsticksEnv
from lerobot_chopsticks.sim.scene import (
    ROBOT_XML,
    build_model,
    control_substeps,
    sticks,
)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return build_model("cube")


def test_stick_geometry_is_the_compiled_robots():
    robot = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    # The tip site's distance from the hinge along the bottom stick, and the front segments' radius.
    assert sticks().length == robot.site("tip").pos[0] == 0.2175
    assert sticks().radius == robot.geom("bottom_front").size[0] == robot.geom("top_front").size[0] == 0.0025


def test_top_stick_tip_meets_the_bottom_tip_at_opening_zero():
    robot = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    data = mujoco.MjData(robot)
    mujoco.mj_forward(robot, data)
    top = robot.geom("top_front")
    # The top front segment's ends (a capsule along its local z after compilation): one is at the tip.
    axis = data.geom_xmat[top.id].reshape(3, 3)[:, 2] * robot.geom_size[top.id, 1]
    ends = data.geom_xpos[top.id] + np.array([axis, -axis])
    assert np.linalg.norm(ends - data.site("tip").xpos, axis=1).min() < 5e-4


def test_control_rate_is_a_whole_number_of_physics_steps(model):
    env = ChopsticksEnv()
    assert env.substeps == control_substeps(model, layout.FPS) == 5
    assert env.substeps * model.opt.timestep == pytest.approx(1 / layout.FPS, rel=1e-12)
    assert env.metadata["render_fps"] == layout.FPS
    with pytest.raises(ValueError, match="whole number"):
        control_substeps(model, 300)


def test_actuator_ctrlranges_are_the_joint_ranges(model):
    for name in (*ARM_JOINTS, OPENING_JOINT):
        actuator, joint = model.actuator(name), model.joint(name)
        assert actuator.trnid[0] == joint.id
        assert model.actuator_ctrllimited[actuator.id]
        np.testing.assert_array_equal(actuator.ctrlrange, joint.range)


def test_opening_range_is_the_opening_joints_range(model):
    np.testing.assert_array_equal(layout.OPENING_RANGE, model.joint(OPENING_JOINT).range)


@pytest.mark.parametrize("task", sorted(OBJECTS))
def test_object_geom_takes_the_scene_default_class_and_the_objects_size_and_mass(task):
    spec, m = OBJECTS[task], build_model(task)
    geom = m.geom("object")
    sphere = spec.shape == "sphere"
    assert geom.type[0] == (mujoco.mjtGeom.mjGEOM_SPHERE if sphere else mujoco.mjtGeom.mjGEOM_BOX)
    assert geom.size[0] == spec.half_size
    assert m.body_mass[geom.bodyid[0]] == pytest.approx(spec.mass, rel=1e-12)
    assert geom.condim[0] == (6 if sphere else 4)
    np.testing.assert_array_equal(geom.friction, [0.8, 0.02, 0.0005])
    np.testing.assert_array_equal(geom.solref, [0.004, 1.0])
    np.testing.assert_array_equal(geom.solimp, [0.95, 0.99, 0.001, 0.5, 2.0])
    assert (geom.contype[0], geom.conaffinity[0]) == (1, 3)


def test_home_keyframe_is_the_layouts_home_pose(model):
    """The keyframe's joints are what the nominal IK solves for layout's home pose (to the float on
    the Intel Xeon that wrote them, within 1e-15 on other CPUs, whose BLAS kernels differ in the
    last bit); its opening is layout's; the env starts there (before its seeded jitter)."""
    from lerobot_chopsticks.sim.kinematics import Kinematics

    home = model.key("home")
    arm = [model.joint(j).qposadr[0] for j in ARM_JOINTS]
    opening = model.joint(OPENING_JOINT).qposadr[0]
    quat = layout.orientation_quat(0.0, layout.HOME_PITCH, layout.HOME_ROLL)
    q, residual = Kinematics().solve_ik(
        layout.HOME_POSE, quat, np.array([0.0, -1.4, 2.2, 0.0, 0.0, layout.HOME_ROLL])
    )
    assert residual < 1e-5  # the IK's tolerance
    np.testing.assert_allclose(home.qpos[arm], q, rtol=0, atol=1e-15)
    assert home.qpos[opening] == layout.HOME_OPENING
    np.testing.assert_array_equal(home.ctrl, home.qpos[[*arm, opening]])
    np.testing.assert_allclose(Kinematics().tip_pose(home.qpos[arm]), layout.home_pose()[:7], atol=1e-5)
    env = ChopsticksEnv(actuation_noise=0.0)
    np.testing.assert_array_equal(env._home_q, home.qpos[arm])
    assert env._home_opening == layout.HOME_OPENING
