<?xml version="1.0" ?>

<!--
  hetnet-uav airframe: a 1.5 kg X-quadrotor of the DJI F450 / 3DR Iris class
  (paper Table I: M_u = 1.5 kg). gym-pybullet-drones URDF format: the <properties>
  tag comes first, base_link holds inertial (origin, mass, inertia), visual,
  collision (origin, cylinder) in that order, then prop0..prop3 and center_of_mass links.

  arm           0.225 m        DJI F450 wheelbase 450 mm -> centre-to-motor 0.225 m
  kf            1.558e-7 N/rpm^2   C_T = 0.11 (static, 10 in prop), kf = C_T rho D^4 / 3600
  km            2.576e-9 N m/rpm^2 C_P = 0.045, C_Q = C_P / (2 pi), km = C_Q rho D^5 / 3600
  thrust2weight 2.2            design choice within the 2-2.5 of this class
  prop_radius   0.127 m        10 in (0.254 m) propeller
  drag_coeff_*  N/(m/s)/(rad/s)  rotor drag: PX4 Iris rotorDragCoefficient 1.75e-4 (xy);
                               z scaled by gym-pybullet-drones cf2x's z/xy ratio
  gnd_eff_coeff 1.0            Cheeseman-Bennett: T_IGE/T_OGE ~ 1 + (R / 4 z)^2
  dw_coeff_*    cf2x values scaled by weight (dw_1) and prop-radius (dw_3) ratios;
                               not used by the dyn / pybullet backends (no downwash model)
  inertia       PX4 Iris SITL model (1.5 kg): 0.029125, 0.029125, 0.055225 kg m^2
  Sources and derivations: docs/modeling/sim.md.
-->
<robot name="hetnet_quad">

  <properties arm="0.225" kf="1.558e-7" km="2.576e-9" thrust2weight="2.2" max_speed_kmh="72" gnd_eff_coeff="1.0" prop_radius="0.127" drag_coeff_xy="1.75e-4" drag_coeff_z="1.966e-4" dw_coeff_1="126000" dw_coeff_2="0.16" dw_coeff_3="-0.6"/>

  <link name="base_link">

    <inertial>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.029125" ixy="0.0" ixz="0.0" iyy="0.029125" iyz="0.0" izz="0.055225"/>
    </inertial>

    <visual>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <geometry>
        <box size="0.45 0.05 0.04"/>
      </geometry>
      <material name="grey">
        <color rgba=".5 .5 .5 1"/>
      </material>
    </visual>

    <!-- disc enclosing the props: radius = arm + prop_radius -->
    <collision>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <geometry>
        <cylinder radius="0.352" length="0.1"/>
      </geometry>
    </collision>

  </link>

  <!-- X configuration: rotor i at (+-arm/sqrt2, +-arm/sqrt2, 0); 0 and 2 turn one way, 1 and 3 the other -->
  <link name="prop0_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0.1591 0.1591 0"/>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="prop0_joint" type="fixed">
    <parent link="base_link"/>
    <child link="prop0_link"/>
  </joint>

  <link name="prop1_link">
    <inertial>
      <origin rpy="0 0 0" xyz="-0.1591 0.1591 0"/>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="prop1_joint" type="fixed">
    <parent link="base_link"/>
    <child link="prop1_link"/>
  </joint>

  <link name="prop2_link">
    <inertial>
      <origin rpy="0 0 0" xyz="-0.1591 -0.1591 0"/>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="prop2_joint" type="fixed">
    <parent link="base_link"/>
    <child link="prop2_link"/>
  </joint>

  <link name="prop3_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0.1591 -0.1591 0"/>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="prop3_joint" type="fixed">
    <parent link="base_link"/>
    <child link="prop3_link"/>
  </joint>

  <link name="center_of_mass_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="center_of_mass_joint" type="fixed">
    <parent link="base_link"/>
    <child link="center_of_mass_link"/>
  </joint>

</robot>
