<!-- Quanser Aero in its 2-DOF helicopter configuration, a member of the
two-rotor gimballed-beam family (heli2dof.xml is the thesis rig).

Every number below is derived in mjcf/README.md ("The Quanser Aero") from the
public parameters of the dataset author's model and the dataset's notes, but
the rotors' torque ripple (below). Same element names as
heli2dof.xml: joints yaw (outer) and pitch (inner, positive = main-rotor end
up), bodies yaw_frame and beam, sites pitch_rotor (main rotor) and yaw_rotor
(tail rotor), actuators Vp and Vy taking volts as ctrl.

The rotors' thrust is a signed square of their speed: each actuator's state
(dyntype filter, the motor lag) is the rotor speed in volts, and its gain is
user-defined (gaintype user, gainprm[0] = thrust per V²): heli_mj.model installs
the callback gain = gainprm[0]·|act|, so force = gainprm[0]·act·|act|. The
rotor's inertia gives the beam a reaction torque while the rotor accelerates,
gainprm[1]·(ctrl − act)/τ about the rotor axis (heli_mj.model's passive-force
callback; gainprm[1] = rotor inertia × rotor speed per volt, signed as the
drag reaction torque). An optional gainprm[2] scales the thrust while the
rotor turns backwards (act < 0): a fixed-pitch propeller's blades are shaped
for one direction; absent or 0, the thrust is the same both ways (the preset).
An optional gainprm[6] = c (V) adds a term linear in the rotor speed, force =
gainprm[0]·act·(|act| + c); absent or 0, the signed square (the preset).
gainprm[3:6] = (r, Ω, φ): the rotor's torque ripple, r·act·|act|·sin(Ω·t + φ)
about its axis, which shakes the beam (the main rotor's the yaw, the tail
rotor's the pitch). The values here not from the author's model: the
shared closed loops choose them (benchmarks/ripple_study.md; mjcf/README.md,
"Torque ripple").
-->
<mujoco model="aero">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81" tolerance="1e-12">
    <!-- nothing collides; the constraint solver stays on: it applies the joints' Coulomb friction
         (frictionloss). Without warmstart every solve starts afresh, and with a tolerance near round-off
         it ends at the exact optimum (the analytic twin's friction to round-off, a joint sticking too)
         instead of wherever the default 1e-8 stops it -->
    <flag contact="disable" warmstart="disable"/>
  </option>

  <default>
    <default class="aero">
      <geom contype="0" conaffinity="0" group="2"/>
      <default class="structure">
        <geom rgba="0.2 0.2 0.22 1"/>
      </default>
      <default class="rotor">
        <geom type="cylinder" size="0.06 0.003" rgba="0.15 0.45 0.85 0.6"/>
        <site type="cylinder" size="0.008 0.015" rgba="0.9 0.2 0.2 1" group="3"/>
      </default>
      <default class="shield">
        <geom type="cylinder" size="0.07 0.02" rgba="0.1 0.1 0.1 0.3"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="aero">
      <geom name="base_plate" class="structure" type="cylinder" size="0.1 0.01" pos="0 0 0.01"/>
      <geom name="mast" class="structure" type="cylinder" size="0.02 0.14" pos="0 0 0.15"/>
      <body name="yaw_frame" pos="0 0 0.3">
        <joint name="yaw" type="hinge" axis="0 0 1" damping="0.0075" frictionloss="0.0005926496240670919"/>
        <inertial pos="0 0 0" mass="0.526" diaginertia="0.0001562 0.0001562 0.0001562"/>
        <geom name="yoke" class="structure" type="box" size="0.02 0.03 0.02"/>
        <body name="beam">
          <joint name="pitch" type="hinge" axis="0 -1 0" damping="0.0031"/>
          <inertial pos="0 0 -0.016" mass="0.2" diaginertia="1e-06 0.0183188 0.0183188"/>
          <geom name="beam" class="structure" type="capsule" size="0.01" fromto="-0.158 0 0 0.158 0 0"/>
          <geom name="pitch_propeller" class="rotor" pos="0.158 0 0.02"/>
          <geom name="pitch_shield" class="shield" pos="0.158 0 0.02"/>
          <site name="pitch_rotor" class="rotor" pos="0.158 0 0"/>
          <geom name="yaw_propeller" class="rotor" pos="-0.158 -0.02 0" zaxis="0 -1 0"/>
          <geom name="yaw_shield" class="shield" pos="-0.158 -0.02 0" zaxis="0 -1 0"/>
          <site name="yaw_rotor" class="rotor" pos="-0.158 0 0" zaxis="0 -1 0"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- act: rotor speed in volts (first-order lag 0.15 s); force = gainprm[0]·act·|act| along the rotor
         axis (site z), then the reaction torque about it, gear[5] N·m per N of thrust; and while the rotor
         spins up or down, the beam's reaction to it, gainprm[1]·d(act)/dt N·m about the site's z axis; then
         gainprm[2] = 1 (the thrust the same both ways) and the torque ripple gainprm[3:6] -->
    <general name="Vp" site="pitch_rotor" dyntype="filter" dynprm="0.15" gaintype="user"
             gainprm="0.00038060114399999996 -0.00043450000000000004 1 2e-05 173.8 0" gear="0 0 1 0 0 -0.13542857142857143" ctrlrange="-24 24"/>
    <general name="Vy" site="yaw_rotor" dyntype="filter" dynprm="0.15" gaintype="user"
             gainprm="0.00038060114399999996 0.00043450000000000004 1 2e-05 208.56 1" gear="0 0 1 0 0 0.13542857142857143" ctrlrange="-24 24"/>
  </actuator>

  <keyframe>
    <!-- qpos is "yaw pitch"; the centre of mass sits below the pitch axis, so level is the rest -->
    <key name="level" qpos="0 0"/>
  </keyframe>
</mujoco>
