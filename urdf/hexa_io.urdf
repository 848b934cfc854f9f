<?xml version="1.0"?>
<!-- Hexa-IO: an example hexarotor (six legacy rotors, hexagon of radius 0.30 m, +z thrust) with
     two auxiliary rotors that are tilted and offset from the CoM:
     aux_front at [0.35, 0, 0.05] m, thrust axis 20 deg above body +x (towards +z);
     aux_left at [0, 0.35, -0.04] m, thrust axis in azimuth 100 deg from +x, 15 deg below the
     x-y plane. Airframe 3.2 kg, inertia diag(0.045, 0.045, 0.08) kg m^2 about the CoM (origin).
     Primitive visuals only (no mesh files). Rotor constants are in hexa_io.toml. -->
<robot name="hexa_io">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.2"/>
      <inertia ixx="0.045" ixy="0" ixz="0" iyy="0.045" iyz="0" izz="0.08"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.12" length="0.06"/></geometry>
      <material name="frame_dark"><color rgba="0.15 0.15 0.18 1.0"/></material>
    </visual>
  </link>
  <link name="rotor_1">
    <visual>
      <geometry><cylinder radius="0.11" length="0.01"/></geometry>
      <material name="legacy_grey"><color rgba="0.3 0.3 0.3 0.6"/></material>
    </visual>
  </link>
  <joint name="rotor_1_mount" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_1"/>
    <origin xyz="0.259808 0.150000 0.03" rpy="0 0 0"/>
  </joint>
  <link name="rotor_2">
    <visual>
      <geometry><cylinder radius="0.11" length="0.01"/></geometry>
      <material name="legacy_grey"><color rgba="0.3 0.3 0.3 0.6"/></material>
    </visual>
  </link>
  <joint name="rotor_2_mount" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_2"/>
    <origin xyz="0.000000 0.300000 0.03" rpy="0 0 0"/>
  </joint>
  <link name="rotor_3">
    <visual>
      <geometry><cylinder radius="0.11" length="0.01"/></geometry>
      <material name="legacy_grey"><color rgba="0.3 0.3 0.3 0.6"/></material>
    </visual>
  </link>
  <joint name="rotor_3_mount" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_3"/>
    <origin xyz="-0.259808 0.150000 0.03" rpy="0 0 0"/>
  </joint>
  <link name="rotor_4">
    <visual>
      <geometry><cylinder radius="0.11" length="0.01"/></geometry>
      <material name="legacy_grey"><color rgba="0.3 0.3 0.3 0.6"/></material>
    </visual>
  </link>
  <joint name="rotor_4_mount" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_4"/>
    <origin xyz="-0.259808 -0.150000 0.03" rpy="0 0 0"/>
  </joint>
  <link name="rotor_5">
    <visual>
      <geometry><cylinder radius="0.11" length="0.01"/></geometry>
      <material name="legacy_grey"><color rgba="0.3 0.3 0.3 0.6"/></material>
    </visual>
  </link>
  <joint name="rotor_5_mount" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_5"/>
    <origin xyz="-0.000000 -0.300000 0.03" rpy="0 0 0"/>
  </joint>
  <link name="rotor_6">
    <visual>
      <geometry><cylinder radius="0.11" length="0.01"/></geometry>
      <material name="legacy_grey"><color rgba="0.3 0.3 0.3 0.6"/></material>
    </visual>
  </link>
  <joint name="rotor_6_mount" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_6"/>
    <origin xyz="0.259808 -0.150000 0.03" rpy="0 0 0"/>
  </joint>
  <link name="aux_front">
    <visual>
      <geometry><cylinder radius="0.09" length="0.01"/></geometry>
      <material name="aux_orange"><color rgba="1.0 0.5 0.0 0.8"/></material>
    </visual>
  </link>
  <joint name="aux_front_mount" type="fixed">
    <parent link="base_link"/>
    <child link="aux_front"/>
    <origin xyz="0.35 0 0.05" rpy="0.000000000000 1.221730476396 0.000000000000"/>
  </joint>
  <link name="aux_left">
    <visual>
      <geometry><cylinder radius="0.09" length="0.01"/></geometry>
      <material name="aux_orange"><color rgba="1.0 0.5 0.0 0.8"/></material>
    </visual>
  </link>
  <joint name="aux_left_mount" type="fixed">
    <parent link="base_link"/>
    <child link="aux_left"/>
    <origin xyz="0 0.35 -0.04" rpy="3.141592653590 1.308996938996 -1.396263401595"/>
  </joint>
</robot>
