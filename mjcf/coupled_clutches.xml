<!--
  CoupledClutches rig (Modelica.Mechanics.Rotational.Examples.CoupledClutches):

      torque source -> J1 -[clutch1]- J2 -[clutch2]- J3 -[clutch3]- J4

  Four hinge joints about z, each in its own body hung from the world, so the only couplings are
  the clutches. Each body has an explicit inertial with its centre of mass on the hinge axis and
  izz = 1 kg·m², so the joint inertia is exactly 1 kg·m² (inertia is not computed from the geoms,
  armature is 0). Gravity is 0 (it would have no effect anyway: every centre of mass is on its
  axis). The geoms are tiny, massless for the compiler and collide with nothing.

  The three clutches are NOT written here: hmt_mj.peer adds them with hmt_mj.clutch.add_clutch
  through MjSpec, so this rig exercises the same clutch code as the HMT model. The timestep is
  set by the peer runner before the clutches are added.
-->
<mujoco model="coupled_clutches">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="1e-4" gravity="0 0 0" integrator="implicitfast" solver="Newton"
          tolerance="1e-12" iterations="100" ls_iterations="50"/>

  <default>
    <joint type="hinge" axis="0 0 1" armature="0" damping="0" frictionloss="0"/>
    <geom type="sphere" size="0.01" contype="0" conaffinity="0" group="1"/>
  </default>

  <worldbody>
    <body name="J1" pos="0 0 0">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="J1"/>
      <geom/>
    </body>
    <body name="J2" pos="0.1 0 0">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="J2"/>
      <geom/>
    </body>
    <body name="J3" pos="0.2 0 0">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="J3"/>
      <geom/>
    </body>
    <body name="J4" pos="0.3 0 0">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="J4"/>
      <geom/>
    </body>
  </worldbody>

  <actuator>
    <!-- torque source on J1 [N·m]; positive accelerates J1 in the positive direction -->
    <motor name="tau" joint="J1" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
