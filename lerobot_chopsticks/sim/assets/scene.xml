<!--
  The workstation: table, a 20 cm square plate in front of the robot, lights and cameras.
  The object (cube or ball) is added by lerobot_chopsticks.sim.scene, per task.

  Contact settings, and why (see docs/SIM.md): thin sticks must squeeze a 14 mm ball of a
  few grams without it slipping out. Elliptic friction cones with impratio 10 make friction
  hard (little creep at a tangential load), which default pyramidal cones with impratio 1
  do not; condim 4 adds torsional friction so the ball cannot spin out between two contact
  points; stiff but damped contacts (solref 4 ms, solimp 0.95-0.99) keep penetration
  sub-millimetre at a 2 ms step. implicitfast integrates the joint PD damping stably.
-->
<mujoco model="chopsticks_scene">
  <include file="chopsticks_robot.xml"/>
  <!-- The task object (lerobot_chopsticks.sim.scene adds one geom of class "box" (the cube) or "sphere" (a ball),
       with the size and mass of lerobot_chopsticks.objects): plastic on bamboo/ceramic, with the
       sticks' stiff contacts; condim 6 adds rolling friction so that a ball does not roll away
       forever. -->
  <default>
    <default class="object">
      <geom contype="1" conaffinity="3" condim="4" friction="0.8 0.02 0.0005"
            solref="0.004 1" solimp="0.95 0.99 0.001 0.5 2"/>
      <default class="box">
        <geom type="box" rgba="0.85 0.25 0.2 1"/>
      </default>
      <default class="sphere">
        <geom type="sphere" condim="6" rgba="0.2 0.45 0.85 1"/>
      </default>
    </default>
  </default>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="0" offsamples="0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.55 0.52" rgb2="0.5 0.5 0.47" width="256" height="256"/>
    <material name="table" texture="grid" texrepeat="8 8"/>
    <material name="plate" rgba="0.93 0.93 0.9 1"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.3 -0.6 1.2" dir="0.1 0.5 -1" diffuse="0.8 0.8 0.8" castshadow="false"/>
    <light name="fill" pos="0.6 0.6 1.0" dir="-0.1 -0.5 -1" diffuse="0.4 0.4 0.4" castshadow="false"/>
    <geom name="table" type="plane" size="1 1 0.01" material="table" contype="1" conaffinity="3"/>
    <!-- Plate top at z = 0.005. -->
    <geom name="plate" type="box" pos="0.50 0 0.0025" size="0.1 0.1 0.0025" material="plate"
          contype="1" conaffinity="3" friction="0.6 0.02 0.0005" condim="4"/>
    <camera name="front" pos="0.95 -0.45 0.45" xyaxes="0.43 0.9 0 -0.38 0.18 0.91" fovy="40"/>
    <camera name="top" pos="0.50 0 0.75" xyaxes="0 -1 0 1 0 0" fovy="35"/>
  </worldbody>
</mujoco>
