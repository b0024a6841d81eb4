<!--
  A 6-DOF arm holding a pair of chopsticks with one actuated opening hinge, after the robot of
  Ke et al., "Grasping with Chopsticks" (ICRA 2021). Built from primitives only.

  Frames: base at the origin, z up, the table top at z = 0; the arm points along +x at q = 0.
  Joints: base_yaw (z), shoulder_pitch, elbow_pitch, wrist_pitch (y; positive = down),
  wrist_yaw (z), wrist_roll (x, the sticks' own axis), opening (z of the chopsticks frame).
  The bottom stick is fixed to the last link; the top stick hinges 10 mm beside its rear end,
  so that opening = 0 puts the tips together. Site "tip": the bottom stick's tip, with the
  chopsticks frame (x along the stick towards the tip, y towards the top stick, z normal to
  the opening plane). The arm is gravity-compensated (gravcomp), as by a real arm's controller;
  position actuators are the joint PD loop, evaluated every 2 ms physics step (500 Hz).
  This file is also the kinematic model of Pinocchio (pin.buildModelFromMJCF): keep it the
  only description of the robot.
-->
<mujoco model="chopsticks_arm">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="arm">
      <joint damping="2" armature="0.05"/>
      <geom type="capsule" contype="0" conaffinity="0" density="0" rgba="0.78 0.79 0.82 1"/>
      <default class="wrist">
        <joint damping="0.5" armature="0.01"/>
        <geom rgba="0.35 0.36 0.4 1"/>
      </default>
    </default>
    <default class="stick">
      <!-- Bamboo-like sticks. They collide with the object and the plate (contype 2), not with each other. -->
      <geom type="capsule" contype="2" conaffinity="0" condim="4" friction="0.9 0.02 0.0005"
            solref="0.004 1" solimp="0.95 0.99 0.001" density="700" rgba="0.86 0.72 0.48 1"/>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="arm">
      <geom name="base" type="cylinder" size="0.07 0.05" pos="0 0 0.05"/>
      <body name="link1" pos="0 0 0.1" gravcomp="1">
        <inertial pos="0 0 0.05" mass="1.2" diaginertia="0.004 0.004 0.003"/>
        <joint name="base_yaw" axis="0 0 1" range="-1.6 1.6"/>
        <geom fromto="0 0 0 0 0 0.1" size="0.045"/>
        <body name="link2" pos="0 0 0.1" gravcomp="1">
          <inertial pos="0.15 0 0" mass="0.9" diaginertia="0.0006 0.008 0.008"/>
          <joint name="shoulder_pitch" axis="0 1 0" range="-2.2 1.2"/>
          <geom fromto="0 0 0 0.26 0 0" size="0.035"/>
          <body name="link3" pos="0.26 0 0" gravcomp="1">
            <inertial pos="0.12 0 0" mass="0.6" diaginertia="0.0003 0.004 0.004"/>
            <joint name="elbow_pitch" axis="0 1 0" range="-0.3 2.8"/>
            <geom fromto="0 0 0 0.22 0 0" size="0.03"/>
            <body name="link4" pos="0.22 0 0" childclass="wrist" gravcomp="1">
              <inertial pos="0.02 0 0" mass="0.25" diaginertia="0.0001 0.0002 0.0002"/>
              <joint name="wrist_pitch" axis="0 1 0" range="-2 2"/>
              <geom fromto="0 0 0 0.04 0 0" size="0.025"/>
              <body name="link5" pos="0.04 0 0" gravcomp="1">
                <inertial pos="0.02 0 0" mass="0.2" diaginertia="0.0001 0.0001 0.0001"/>
                <joint name="wrist_yaw" axis="0 0 1" range="-1.6 1.6"/>
                <geom fromto="0 0 0 0.04 0 0" size="0.022"/>
                <body name="link6" pos="0.04 0 0" gravcomp="1">
                  <inertial pos="0.01 0 0" mass="0.1" diaginertia="0.00003 0.00003 0.00003"/>
                  <joint name="wrist_roll" axis="1 0 0" range="-2.5 2.5"/>
                  <geom type="box" size="0.012 0.02 0.012" pos="0.01 0.005 0"/>
                  <body name="bottom_stick" pos="0.02 0 0" childclass="stick">
                    <geom name="bottom_rear" fromto="0 0 0 0.1 0 0" size="0.0035"/>
                    <geom name="bottom_front" fromto="0.1 0 0 0.2175 0 0" size="0.0025"/>
                    <site name="tip" pos="0.2175 0 0" size="0.002" rgba="1 0 0 1"/>
                  </body>
                  <!-- Hinge 10 mm beside the bottom stick's rear end; the body is turned by
                       -atan(0.010 / 0.2175) so that its tip meets the bottom tip at opening = 0. -->
                  <body name="top_stick" pos="0.02 0.01 0" euler="0 0 -0.045945" childclass="stick" gravcomp="1">
                    <joint name="opening" axis="0 0 1" range="0 0.4" damping="0.002" armature="0.0002"/>
                    <geom name="top_rear" fromto="0 0 0 0.1 0 0" size="0.0035"/>
                    <geom name="top_front" fromto="0.1 0 0 0.2177 0 0" size="0.0025"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Each ctrlrange is its joint's range, written out: inheritrange="1" computes it as
       centre -/+ half-width, which is 1 ulp off for 1.2 and -0.3 and would change the recorded
       trajectories. tests/test_sim_mjcf.py checks that the two agree. -->
  <actuator>
    <position name="base_yaw" joint="base_yaw" kp="600" kv="30" ctrlrange="-1.6 1.6"/>
    <position name="shoulder_pitch" joint="shoulder_pitch" kp="600" kv="30" ctrlrange="-2.2 1.2"/>
    <position name="elbow_pitch" joint="elbow_pitch" kp="400" kv="20" ctrlrange="-0.3 2.8"/>
    <position name="wrist_pitch" joint="wrist_pitch" kp="100" kv="3" ctrlrange="-2 2"/>
    <position name="wrist_yaw" joint="wrist_yaw" kp="100" kv="3" ctrlrange="-1.6 1.6"/>
    <position name="wrist_roll" joint="wrist_roll" kp="60" kv="1.5" ctrlrange="-2.5 2.5"/>
    <position name="opening" joint="opening" kp="1.5" kv="0.01" ctrlrange="0 0.4"/>
  </actuator>

  <!-- Home, where every episode starts (before its seeded jitter): the arm's joints put the tip at
       lerobot_chopsticks.layout's HOME_POSE with the sticks pitched HOME_PITCH and rolled HOME_ROLL,
       as the nominal Pinocchio IK solves them (written to 17 digits, its exact floats); the opening
       is HOME_OPENING. tests/test_sim_mjcf.py solves the IK again and compares. -->
  <keyframe>
    <key name="home" qpos="-6.091782061122305e-17 -1.5562148689409145 2.2194006659080374 0.03681329212506197 9.215686418198858e-17 0.3 0.12" ctrl="-6.091782061122305e-17 -1.5562148689409145 2.2194006659080374 0.03681329212506197 9.215686418198858e-17 0.3 0.12"/>
  </keyframe>
</mujoco>
