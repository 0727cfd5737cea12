<!-- Unitree Aliengo for legnav_jax: primitive geoms only, numbers and sources in README.md. -->
<mujoco model="aliengo">
  <compiler angle="radian" autolimits="true"/>
  <!-- MJX speed habits (MuJoCo Playground): few solver iterations, no Euler damping. -->
  <option timestep="0.004" iterations="4" ls_iterations="6">
    <flag eulerdamp="disable"/>
  </option>
  <default>
    <joint armature="0.02" damping="0.1"/>
    <!-- Collision layers: bit 1 = floor, bit 2 = walls. Robot geoms never touch each other. -->
    <geom contype="0" conaffinity="0" condim="3" friction="0.8 0.02 0.01"/>
    <default class="abduction">
      <joint axis="1 0 0" range="-1.22 1.22"/>
    </default>
    <default class="hip">
      <joint axis="0 1 0" range="-2.09 4.19"/>
    </default>
    <default class="knee">
      <joint axis="0 1 0" range="-2.78 -0.65"/>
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
      <inertial pos="0.008465 0.004045 -0.000763" mass="11.644" diaginertia="0.052 0.247 0.271"/>
      <geom name="trunk_visual" type="box" size="0.3235 0.075 0.056" contype="0" conaffinity="0" mass="0" rgba="0.9 0.5 0.1 1"/>
      <geom name="trunk_left" type="capsule" size="0.056" fromto="-0.2675 0.019 0 0.2675 0.019 0" contype="2" mass="0" group="3"/>
      <geom name="trunk_right" type="capsule" size="0.056" fromto="-0.2675 -0.019 0 0.2675 -0.019 0" contype="2" mass="0" group="3"/>
      <body name="FR_hip" pos="0.241 -0.051 0">
        <inertial pos="-0.022191 -0.015144 0" mass="1.993" diaginertia="0.00290389 0.00490752 0.00558694"/>
        <joint name="FR_abduction" class="abduction"/>
        <body name="FR_thigh" pos="0 -0.087 0">
          <inertial pos="-0.005607 0.003877 -0.048199" mass="0.639" diaginertia="0.0056668 0.00584723 0.000369811"/>
          <joint name="FR_hip" class="hip"/>
          <geom name="FR_thigh" class="leg" size="0.025" fromto="0 0 0 0 0 -0.25"/>
          <body name="FR_calf" pos="0 0 -0.25">
            <inertial pos="0.002781 0 -0.16" mass="0.267" diaginertia="0.00634137 0.00635516 3.9188e-05"/>
            <joint name="FR_knee" class="knee"/>
            <geom name="FR_calf" class="leg" size="0.014" fromto="0 0 0 0 0 -0.2235"/>
            <geom name="FR_foot" class="foot" size="0.0265" pos="0 0 -0.25"/>
          </body>
        </body>
      </body>
      <body name="FL_hip" pos="0.241 0.051 0">
        <inertial pos="-0.022191 0.015144 0" mass="1.993" diaginertia="0.00290389 0.00490752 0.00558694"/>
        <joint name="FL_abduction" class="abduction"/>
        <body name="FL_thigh" pos="0 0.087 0">
          <inertial pos="-0.005607 -0.003877 -0.048199" mass="0.639" diaginertia="0.0056668 0.00584723 0.000369811"/>
          <joint name="FL_hip" class="hip"/>
          <geom name="FL_thigh" class="leg" size="0.025" fromto="0 0 0 0 0 -0.25"/>
          <body name="FL_calf" pos="0 0 -0.25">
            <inertial pos="0.002781 0 -0.16" mass="0.267" diaginertia="0.00634137 0.00635516 3.9188e-05"/>
            <joint name="FL_knee" class="knee"/>
            <geom name="FL_calf" class="leg" size="0.014" fromto="0 0 0 0 0 -0.2235"/>
            <geom name="FL_foot" class="foot" size="0.0265" pos="0 0 -0.25"/>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.241 -0.051 0">
        <inertial pos="0.022191 -0.015144 0" mass="1.993" diaginertia="0.00290389 0.00490752 0.00558694"/>
        <joint name="RR_abduction" class="abduction"/>
        <body name="RR_thigh" pos="0 -0.087 0">
          <inertial pos="-0.005607 0.003877 -0.048199" mass="0.639" diaginertia="0.0056668 0.00584723 0.000369811"/>
          <joint name="RR_hip" class="hip"/>
          <geom name="RR_thigh" class="leg" size="0.025" fromto="0 0 0 0 0 -0.25"/>
          <body name="RR_calf" pos="0 0 -0.25">
            <inertial pos="0.002781 0 -0.16" mass="0.267" diaginertia="0.00634137 0.00635516 3.9188e-05"/>
            <joint name="RR_knee" class="knee"/>
            <geom name="RR_calf" class="leg" size="0.014" fromto="0 0 0 0 0 -0.2235"/>
            <geom name="RR_foot" class="foot" size="0.0265" pos="0 0 -0.25"/>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.241 0.051 0">
        <inertial pos="0.022191 0.015144 0" mass="1.993" diaginertia="0.00290389 0.00490752 0.00558694"/>
        <joint name="RL_abduction" class="abduction"/>
        <body name="RL_thigh" pos="0 0.087 0">
          <inertial pos="-0.005607 -0.003877 -0.048199" mass="0.639" diaginertia="0.0056668 0.00584723 0.000369811"/>
          <joint name="RL_hip" class="hip"/>
          <geom name="RL_thigh" class="leg" size="0.025" fromto="0 0 0 0 0 -0.25"/>
          <body name="RL_calf" pos="0 0 -0.25">
            <inertial pos="0.002781 0 -0.16" mass="0.267" diaginertia="0.00634137 0.00635516 3.9188e-05"/>
            <joint name="RL_knee" class="knee"/>
            <geom name="RL_calf" class="leg" size="0.014" fromto="0 0 0 0 0 -0.2235"/>
            <geom name="RL_foot" class="foot" size="0.0265" pos="0 0 -0.25"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <!-- Torque motors; ctrlrange = the torque limits. The backend computes the PD. -->
    <motor name="FR_abduction" joint="FR_abduction" ctrlrange="-35.3 35.3"/>
    <motor name="FR_hip" joint="FR_hip" ctrlrange="-35.3 35.3"/>
    <motor name="FR_knee" joint="FR_knee" ctrlrange="-44.4 44.4"/>
    <motor name="FL_abduction" joint="FL_abduction" ctrlrange="-35.3 35.3"/>
    <motor name="FL_hip" joint="FL_hip" ctrlrange="-35.3 35.3"/>
    <motor name="FL_knee" joint="FL_knee" ctrlrange="-44.4 44.4"/>
    <motor name="RR_abduction" joint="RR_abduction" ctrlrange="-35.3 35.3"/>
    <motor name="RR_hip" joint="RR_hip" ctrlrange="-35.3 35.3"/>
    <motor name="RR_knee" joint="RR_knee" ctrlrange="-44.4 44.4"/>
    <motor name="RL_abduction" joint="RL_abduction" ctrlrange="-35.3 35.3"/>
    <motor name="RL_hip" joint="RL_hip" ctrlrange="-35.3 35.3"/>
    <motor name="RL_knee" joint="RL_knee" ctrlrange="-44.4 44.4"/>
  </actuator>
  <!-- MJX collision budget: the wall pairs nearest by bounding sphere per collision
       function, and the contacts kept per condim group (legnav_jax.envs.dynamic
       overrides both from DynamicConfig). -->
  <custom>
    <numeric name="max_geom_pairs" data="8"/>
    <numeric name="max_contact_points" data="16"/>
  </custom>
</mujoco>
