<!-- PyRobot's LoCoBot (a Kobuki base with plates, a 5-DOF arm and a camera mast) for
     legnav_jax: primitive geoms and one convex prism; numbers and sources in params.toml.
     The robot's frame ("trunk") is PyRobot's base_footprint, on the floor between the
     wheels; base_link is 0.0102 m above it. -->
<mujoco model="locobot">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" iterations="4" ls_iterations="6">
    <flag eulerdamp="disable"/>
  </option>
  <custom>
    <numeric name="max_geom_pairs" data="8"/>
    <numeric name="max_contact_points" data="16"/>
  </custom>
  <asset>
    <!-- The Kobuki base, PyRobot's collision cylinder (radius 0.178 m, length 0.10938 m)
         as a 12-sided prism on that circle: MJX has no cylinder-box collision (walls). -->
    <mesh name="base_prism" vertex="0.1780 0.0000 -0.05469  0.1542 0.0890 -0.05469  0.0890 0.1542 -0.05469  0.0000 0.1780 -0.05469  -0.0890 0.1542 -0.05469  -0.1542 0.0890 -0.05469  -0.1780 0.0000 -0.05469  -0.1542 -0.0890 -0.05469  -0.0890 -0.1542 -0.05469  -0.0000 -0.1780 -0.05469  0.0890 -0.1542 -0.05469  0.1542 -0.0890 -0.05469  0.1780 0.0000 0.05469  0.1542 0.0890 0.05469  0.0890 0.1542 0.05469  0.0000 0.1780 0.05469  -0.0890 0.1542 0.05469  -0.1542 0.0890 0.05469  -0.1780 0.0000 0.05469  -0.1542 -0.0890 0.05469  -0.0890 -0.1542 0.05469  -0.0000 -0.1780 0.05469  0.0890 -0.1542 0.05469  0.1542 -0.0890 0.05469"/>
  </asset>
  <default>
    <!-- Collision layers: bit 1 = floor, bit 2 = walls. Robot geoms never touch each other. -->
    <geom contype="0" conaffinity="0" condim="3" friction="1.0 0.02 0.01"/>
    <default class="wall">
      <geom type="box" conaffinity="2" condim="1" priority="1" rgba="0.6 0.6 0.6 1"/>
    </default>
    <!-- Parts that carry mass only (their shapes are PyRobot's meshes; boxes of about
         their size here), never colliding. -->
    <default class="mass">
      <geom type="box" group="3" rgba="0.8 0.8 0.9 1"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" conaffinity="1" rgba="0.8 0.8 0.8 1"/>
    <!-- Wall slots: the backend writes the scene boxes nearest the robot here. -->
    <geom name="wall0" class="wall" pos="10000 10000 1.25" size="0.1 0.1 1.25"/>
    <geom name="wall1" class="wall" pos="10010 10000 1.25" size="0.1 0.1 1.25"/>
    <geom name="wall2" class="wall" pos="10020 10000 1.25" size="0.1 0.1 1.25"/>
    <geom name="wall3" class="wall" pos="10030 10000 1.25" size="0.1 0.1 1.25"/>
    <body name="trunk" pos="0 0 0">
      <freejoint name="root"/>
      <!-- Kobuki base, 2.4 kg (PyRobot base.urdf.xacro); touches walls, and the floor
           only on rough ground (its underside is 15 mm up). -->
      <geom name="base" type="mesh" mesh="base_prism" pos="0 0 0.06969" contype="3" mass="2.4"
            rgba="0.2 0.2 0.2 1"/>
      <!-- Two plates, 2 x 0.640 kg, at base_link + (0.0973, 0, 0.0902). -->
      <geom name="plates" class="mass" pos="0.0973 0 0.1028" size="0.12 0.12 0.005" mass="1.280"/>
      <!-- The arm, folded: its links sum to 1.235 kg (PyRobot arm.urdf.xacro). -->
      <geom name="arm" class="mass" pos="0.0973 0 0.21" size="0.04 0.04 0.1" mass="1.235"/>
      <!-- Camera mast, 0.508 kg, centre of mass 0.178 m above its mount at base_link +
           (-0.0375, 0, 0.1331). -->
      <geom name="mast" class="mass" pos="-0.0339 0 0.3215" size="0.03 0.03 0.2" mass="0.508"/>
      <!-- Pan-tilt head and camera, 0.111 kg, about 0.60 m above the floor. -->
      <geom name="head" class="mass" pos="0.02 0 0.60" size="0.03 0.06 0.02" mass="0.111"/>
      <!-- Casters (PyRobot caster.urdf.xacro: radius 0.017 m, frictionless: condim 1 with
           priority over the floor's condim 3), front and back. -->
      <geom name="caster_front" type="sphere" size="0.017" pos="0.115 0 0.0172" contype="1"
            condim="1" priority="2" mass="0.01"/>
      <geom name="caster_back" type="sphere" size="0.017" pos="-0.135 0 0.0192" contype="1"
            condim="1" priority="2" mass="0.01"/>
      <!-- Wheels (PyRobot wheel.urdf.xacro): radius 0.0352 m, 0.230 m apart, axle at
           base_link + 0.025 m, 10 g with PyRobot's inertia of 0.001 kg m^2. Spheres: MJX
           has no cylinder-height-field collision. Turning about +y drives forward. -->
      <body name="wheel_left" pos="0 0.115 0.0352">
        <joint name="wheel_left" type="hinge" axis="0 1 0" damping="0"/>
        <inertial pos="0 0 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
        <geom name="wheel_left" type="sphere" size="0.0352" contype="1" mass="0"/>
      </body>
      <body name="wheel_right" pos="0 -0.115 0.0352">
        <joint name="wheel_right" type="hinge" axis="0 1 0" damping="0"/>
        <inertial pos="0 0 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
        <geom name="wheel_right" type="sphere" size="0.0352" contype="1" mass="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <!-- Wheel torque limit: PyRobot's Gazebo differential-drive plugin (wheelTorque 1.0). -->
    <motor name="wheel_left" joint="wheel_left" ctrlrange="-1 1"/>
    <motor name="wheel_right" joint="wheel_right" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
