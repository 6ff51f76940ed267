<!--
  The 4-range tractor HMT on its test bench: topology, names and visuals.

  Every shaft is a hinge joint about its own axis; the HSU leakage is a slide joint whose
  coordinate is leaked volume in cm³. Everything numeric that hmt_mj.params owns (inertias,
  gear ratios, the Willis couplings, clutch tendons, HSU stiffness and leakage, actuator gains,
  the timestep) is set by hmt_mj.model.build_spec from the parameter set, not here: the
  placeholders below (mass 1, inertia 1) are overwritten. The file still compiles and opens in
  the viewer on its own.

  Power path (PHYSICS.md §1): input = sun S1 -> gear e_p -> pump; the pump and motor are joined
  by the HSU pressure; motor -> gear m_R -> ring; S1, ring and carrier form the first planetary
  (Willis), S2 sits on the same lever (q); carrier = odd clutch shaft (CL1, CL3), S2 = even
  clutch shaft (CL2, CL4); each range clutch couples its shaft to the sub-shift output through
  its range gear; FOR/REV couple the sub-shift output to the HMT output; the dynamometer holds
  the emulated vehicle inertia on the HMT output.
-->
<mujoco model="hmt">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="2e-4" integrator="implicitfast" gravity="0 0 0">
    <!-- No contacts in a drivetrain; islands off so friction-row states are never stale. -->
    <flag contact="disable" island="disable"/>
  </option>

  <default>
    <default class="shaft">
      <joint type="hinge" axis="1 0 0" damping="0" armature="0" limited="false"/>
      <geom type="cylinder" contype="0" conaffinity="0" group="1" rgba="0.6 0.6 0.65 1"
            euler="0 1.5708 0" density="0"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 -1 2" dir="0 0.5 -1"/>
    <body name="input" pos="0 0 0.30">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="input" class="shaft"/>
      <geom class="shaft" size="0.03 0.15" rgba="0.8 0.3 0.2 1"/>
    </body>
    <body name="sun1" pos="0.25 0 0.30">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="sun1" class="shaft"/>
      <geom class="shaft" size="0.04 0.02"/>
    </body>
    <body name="pump" pos="0 0 0.10">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="pump" class="shaft"/>
      <geom class="shaft" size="0.06 0.05" rgba="0.2 0.4 0.8 1"/>
    </body>
    <body name="motor" pos="0.2 0 0.10">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="motor" class="shaft"/>
      <geom class="shaft" size="0.06 0.05" rgba="0.2 0.6 0.8 1"/>
    </body>
    <body name="ring" pos="0.35 0 0.30">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="ring" class="shaft"/>
      <geom class="shaft" size="0.09 0.02"/>
    </body>
    <body name="carrier" pos="0.30 0 0.30">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="carrier" class="shaft"/>
      <geom class="shaft" size="0.07 0.03"/>
    </body>
    <body name="sun2" pos="0.40 0 0.30">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="sun2" class="shaft"/>
      <geom class="shaft" size="0.035 0.02"/>
    </body>
    <body name="odd_shaft" pos="0.60 0 0.38">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="odd_shaft" class="shaft"/>
      <geom class="shaft" size="0.025 0.15" rgba="0.3 0.7 0.3 1"/>
    </body>
    <body name="even_shaft" pos="0.60 0 0.22">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="even_shaft" class="shaft"/>
      <geom class="shaft" size="0.025 0.15" rgba="0.7 0.7 0.3 1"/>
    </body>
    <body name="subshift_out" pos="0.95 0 0.30">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="subshift_out" class="shaft"/>
      <geom class="shaft" size="0.03 0.12"/>
    </body>
    <body name="hmt_out" pos="1.20 0 0.30">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="hmt_out" class="shaft"/>
      <geom class="shaft" size="0.03 0.08" rgba="0.8 0.5 0.1 1"/>
    </body>
    <body name="vehicle" pos="1.45 0 0.30">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="vehicle" class="shaft"/>
      <geom class="shaft" size="0.15 0.05" rgba="0.3 0.3 0.3 1"/>
    </body>
    <!-- HSU leakage: a slide joint whose coordinate is the leaked volume in cm³; its damping is
         1/C_L so the leak flow is C_L·ΔP (set by build_spec). -->
    <body name="hsu_leak" pos="0.1 0 0.0">
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="hsu_leak" type="slide" axis="0 0 1" limited="false"/>
      <geom type="box" size="0.01 0.01 0.01" contype="0" conaffinity="0" group="2" density="0"/>
    </body>
  </worldbody>

  <actuator>
    <!-- Bench traction motor: a speed loop with finite torque (gains set by build_spec). -->
    <velocity name="drive" joint="input" kv="1" forcelimited="true" forcerange="-1 1"/>
    <!-- Dynamometer: load torque set point in N·m acting against positive output rotation. -->
    <motor name="dyno" joint="vehicle" gear="-1"/>
  </actuator>
</mujoco>
