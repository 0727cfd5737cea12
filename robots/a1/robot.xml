<!-- Unitree A1 for legnav_jax: primitive geoms only, numbers and sources in README.md. -->
<mujoco model="a1">
  <compiler angle="radian" autolimits="true"/>
  <!-- MJX speed habits (MuJoCo Playground): few solver iterations, no Euler damping. -->
  <option timestep="0.004" iterations="4" ls_iterations="6">
    <flag eulerdamp="disable"/>
  </option>
  <default>
    <joint armature="0.01" damping="0.1"/>
    <!-- Collision layers: bit 1 = floor, bit 2 = walls. Robot geoms never touch each other. -->
    <geom contype="0" conaffinity="0" condim="3" friction="0.8 0.02 0.01"/>
    <default class="abduction">
      <joint axis="1 0 0" range="-0.8 0.8"/>
    </default>
    <default class="hip">
      <joint axis="0 1 0" range="-1.05 4.19"/>
    </default>
    <default class="knee">
      <joint axis="0 1 0" range="-2.7 -0.92"/>
    </default>
    <default class="leg">
      <geom type="capsule" contype="2"/>
    </default>
    <default class="foot">
      <geom type="sphere" contype="3"/>
    </default>
    <default class="wall">
      <geom type="box" conaffinity="2" condim="1" priority="1" rgba="0.6 0.6 0.6 1"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" conaffinity="1" rgba="0.8 0.8 0.8 1"/>
    <!-- Wall slots: the dynamic backend writes the scene boxes nearest the robot here. -->
    <geom name="wall0" class="wall" pos="10000 10000 1.25" size="0.1 0.1 1.25"/>
    <geom name="wall1" class="wall" pos="10010 10000 1.25" size="0.1 0.1 1.25"/>
    <geom name="wall2" class="wall" pos="10020 10000 1.25" size="0.1 0.1 1.25"/>
    <geom name="wall3" class="wall" pos="10030 10000 1.25" size="0.1 0.1 1.25"/>
    <body name="trunk" pos="0 0 0.5">
      <freejoint name="root"/>
      <inertial pos="0.012731 0.002186 0.000515" mass="4.713" diaginertia="0.016 0.038 0.046"/>
      <geom name="trunk_visual" type="box" size="0.1335 0.097 0.057" contype="0" conaffinity="0" mass="0" rgba="0.9 0.5 0.1 1"/>
      <geom name="trunk_left" type="capsule" size="0.057" fromto="-0.0765 0.04 0 0.0765 0.04 0" contype="2" mass="0" group="3"/>
      <geom name="trunk_right" type="capsule" size="0.057" fromto="-0.0765 -0.04 0 0.0765 -0.04 0" contype="2" mass="0" group="3"/>
      <body name="FR_hip" pos="0.183 -0.047 0">
        <inertial pos="-0.003311 -0.000635 0" mass="0.696" diaginertia="0.000469246 0.00080749 0.000552929"/>
        <joint name="FR_abduction" class="abduction"/>
        <body name="FR_thigh" pos="0 -0.085 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013" diaginertia="0.00552906 0.00513934 0.00136779"/>
          <joint name="FR_hip" class="hip"/>
          <geom name="FR_thigh" class="leg" size="0.02" fromto="0 0 0 0 0 -0.2"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.12" mass="0.226" diaginertia="0.003 0.003014 3.2426e-05"/>
            <joint name="FR_knee" class="knee"/>
            <geom name="FR_calf" class="leg" size="0.012" fromto="0 0 0 0 0 -0.18"/>
            <geom name="FR_foot" class="foot" size="0.02" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
      <body name="FL_hip" pos="0.183 0.047 0">
        <inertial pos="-0.003311 0.000635 0" mass="0.696" diaginertia="0.000469246 0.00080749 0.000552929"/>
        <joint name="FL_abduction" class="abduction"/>
        <body name="FL_thigh" pos="0 0.085 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013" diaginertia="0.00552906 0.00513934 0.00136779"/>
          <joint name="FL_hip" class="hip"/>
          <geom name="FL_thigh" class="leg" size="0.02" fromto="0 0 0 0 0 -0.2"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.12" mass="0.226" diaginertia="0.003 0.003014 3.2426e-05"/>
            <joint name="FL_knee" class="knee"/>
            <geom name="FL_calf" class="leg" size="0.012" fromto="0 0 0 0 0 -0.18"/>
            <geom name="FL_foot" class="foot" size="0.02" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.183 -0.047 0">
        <inertial pos="0.003311 -0.000635 0" mass="0.696" diaginertia="0.000469246 0.00080749 0.000552929"/>
        <joint name="RR_abduction" class="abduction"/>
        <body name="RR_thigh" pos="0 -0.085 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013" diaginertia="0.00552906 0.00513934 0.00136779"/>
          <joint name="RR_hip" class="hip"/>
          <geom name="RR_thigh" class="leg" size="0.02" fromto="0 0 0 0 0 -0.2"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.12" mass="0.226" diaginertia="0.003 0.003014 3.2426e-05"/>
            <joint name="RR_knee" class="knee"/>
            <geom name="RR_calf" class="leg" size="0.012" fromto="0 0 0 0 0 -0.18"/>
            <geom name="RR_foot" class="foot" size="0.02" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.183 0.047 0">
        <inertial pos="0.003311 0.000635 0" mass="0.696" diaginertia="0.000469246 0.00080749 0.000552929"/>
        <joint name="RL_abduction" class="abduction"/>
        <body name="RL_thigh" pos="0 0.085 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013" diaginertia="0.00552906 0.00513934 0.00136779"/>
          <joint name="RL_hip" class="hip"/>
          <geom name="RL_thigh" class="leg" size="0.02" fromto="0 0 0 0 0 -0.2"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.12" mass="0.226" diaginertia="0.003 0.003014 3.2426e-05"/>
            <joint name="RL_knee" class="knee"/>
            <geom name="RL_calf" class="leg" size="0.012" fromto="0 0 0 0 0 -0.18"/>
            <geom name="RL_foot" class="foot" size="0.02" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <!-- Torque motors; ctrlrange = the torque limits. The backend computes the PD. -->
    <motor name="FR_abduction" joint="FR_abduction" ctrlrange="-33.5 33.5"/>
    <motor name="FR_hip" joint="FR_hip" ctrlrange="-33.5 33.5"/>
    <motor name="FR_knee" joint="FR_knee" ctrlrange="-33.5 33.5"/>
    <motor name="FL_abduction" joint="FL_abduction" ctrlrange="-33.5 33.5"/>
    <motor name="FL_hip" joint="FL_hip" ctrlrange="-33.5 33.5"/>
    <motor name="FL_knee" joint="FL_knee" ctrlrange="-33.5 33.5"/>
    <motor name="RR_abduction" joint="RR_abduction" ctrlrange="-33.5 33.5"/>
    <motor name="RR_hip" joint="RR_hip" ctrlrange="-33.5 33.5"/>
    <motor name="RR_knee" joint="RR_knee" ctrlrange="-33.5 33.5"/>
    <motor name="RL_abduction" joint="RL_abduction" ctrlrange="-33.5 33.5"/>
    <motor name="RL_hip" joint="RL_hip" ctrlrange="-33.5 33.5"/>
    <motor name="RL_knee" joint="RL_knee" ctrlrange="-33.5 33.5"/>
  </actuator>
  <!-- MJX collision budget: the wall pairs nearest by bounding sphere per collision
       function, and the contacts kept per condim group (legnav_jax.envs.dynamic
       overrides both from DynamicConfig). -->
  <custom>
    <numeric name="max_geom_pairs" data="8"/>
    <numeric name="max_contact_points" data="16"/>
  </custom>
</mujoco>
