<!-- 2-DOF laboratory helicopter (Quanser-style gimballed beam), thrust mode.

Every number below is derived in mjcf/README.md from thesis Table 5-1.
heli_mj reads the physical parameters back from the compiled model
(heli_mj.params.HeliParams.from_model): this file is their only home.

Joints: yaw (outer, about world z) then pitch (inner, about the beam's
horizontal normal; positive = nose up). Actuators take volts as ctrl.
-->
<mujoco model="heli2dof">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81">
    <!-- nothing collides and nothing is limited: skipping collision and the
         constraint solver makes each RK4 step about a third cheaper -->
    <flag contact="disable" constraint="disable"/>
  </option>

  <default>
    <default class="heli2dof">
      <geom contype="0" conaffinity="0" group="2"/>
      <default class="structure">
        <geom rgba="0.25 0.25 0.28 1"/>
      </default>
      <default class="beam">
        <geom type="capsule" size="0.012" rgba="0.75 0.75 0.78 1"/>
      </default>
      <default class="rotor">
        <geom type="cylinder" size="0.1 0.004" rgba="0.15 0.45 0.85 0.6"/>
        <site type="cylinder" size="0.01 0.02" rgba="0.9 0.2 0.2 1" group="3"/>
      </default>
      <default class="shield">
        <geom type="cylinder" size="0.105 0.02" rgba="0.2 0.2 0.2 0.25"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="heli2dof">
      <geom name="base_plate" class="structure" type="box" size="0.15 0.15 0.01" pos="0 0 0.01"/>
      <geom name="mast" class="structure" type="cylinder" size="0.015 0.17" pos="0 0 0.19"/>
      <body name="yaw_frame" pos="0 0 0.38">
        <joint name="yaw" type="hinge" axis="0 0 1" damping="0.318"/>
        <inertial pos="0 0 0" mass="0.1" diaginertia="0.0048 0.0048 0.0048"/>
        <geom name="yoke" class="structure" type="box" size="0.02 0.03 0.02"/>
        <body name="beam">
          <joint name="pitch" type="hinge" axis="0 -1 0" damping="0.8"/>
          <inertial pos="0.186 0 0" mass="1.3872" diaginertia="0.0384 0.0384 0.0384"/>
          <geom name="beam" class="beam" fromto="-0.2 0 0 0.2 0 0"/>
          <geom name="pitch_motor" class="structure" type="cylinder" size="0.02 0.03" pos="0.2 0 -0.01"/>
          <geom name="pitch_propeller" class="rotor" pos="0.2 0 0.025"/>
          <geom name="pitch_shield" class="shield" pos="0.2 0 0.025"/>
          <site name="pitch_rotor" class="rotor" pos="0.2 0 0"/>
          <geom name="yaw_motor" class="structure" type="cylinder" size="0.02 0.03" pos="-0.2 0.01 0" zaxis="0 1 0"/>
          <geom name="yaw_propeller" class="rotor" pos="-0.2 -0.025 0" zaxis="0 -1 0"/>
          <geom name="yaw_shield" class="shield" pos="-0.2 -0.025 0" zaxis="0 -1 0"/>
          <site name="yaw_rotor" class="rotor" pos="-0.2 0 0" zaxis="0 -1 0"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- thrust along the rotor axis (site z) then reaction torque about it, per volt -->
    <motor name="Vp" site="pitch_rotor" gear="0 0 1.02 0 0 0.0219" ctrlrange="-25 25"/>
    <motor name="Vy" site="yaw_rotor" gear="0 0 0.36 0 0 0.0068" ctrlrange="-15 15"/>
  </actuator>

  <!-- no <sensor>: mj_step fills sensordata before it integrates, so after a
       step a jointpos/jointvel sensor reports the previous step's state.
       heli_mj reads qpos/qvel by joint name instead (mjcf/README.md). -->

  <keyframe>
    <!-- qpos is "yaw pitch" (yaw is the outer joint); ctrl is "Vp Vy" -->
    <key name="level" qpos="0 0"/>
    <key name="hanging" qpos="0 -1.5707963267948966"/>
    <!-- beam level at rest: K·[Vp, Vy] = [m·g·l_cm, 0], derived in mjcf/README.md -->
    <key name="hover" qpos="0 0" ctrl="12.534776708292407 -3.8126612487722733"/>
  </keyframe>
</mujoco>
