<?xml version="1.0"?>
<!-- Quad-IO: the paper's re-targeted quadrotor (Mizzoni, Afifi, Franchi), variant "tip".
     Airframe 2.25 kg, 0.0207 I3 kg m^2 about the CoM (body origin); four legacy rotors in X layout
     (thrust along their frame z = body +z); two auxiliary rotors whose thrust lines pass through
     the CoM along body +x (aux_x, the paper's f1) and body +y (aux_y, f2).
     Rotor constants and limits are in the platform file (quad_io*.toml) next to this URDF. -->
<robot name="quad_io">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.25"/>
      <inertia ixx="0.0207" ixy="0" ixz="0" iyy="0.0207" iyz="0" izz="0.0207"/>
    </inertial>
    <!-- hector's airframe mesh has its four rotors in "+" layout at 0.263 m: turned by 45 deg
         and scaled by 0.874527 so they sit on this vehicle's "X" rotors (0.230001 m), the one
         set of legacy rotors drawn (playback draws no other disc for them); lowered so that
         their propeller plane (0.03 m in the mesh) is the rotor frames' plane (0.02 m) -->
    <visual>
      <origin xyz="0 0 -0.006236" rpy="0 0 0.7853981633974483"/>
      <geometry>
        <mesh filename="package://example-robot-data/robots/hector_description/meshes/quadrotor/quadrotor_base.dae" scale="0.874527 0.874527 0.874527"/>
      </geometry>
    </visual>
  </link>
  <link name="rotor_front_left">
  </link>
  <joint name="rotor_front_left_mount" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_front_left"/>
    <origin xyz="0.162635 0.162635 0.02" rpy="0 0 0"/>
  </joint>
  <link name="rotor_rear_left">
  </link>
  <joint name="rotor_rear_left_mount" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_rear_left"/>
    <origin xyz="-0.162635 0.162635 0.02" rpy="0 0 0"/>
  </joint>
  <link name="rotor_rear_right">
  </link>
  <joint name="rotor_rear_right_mount" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_rear_right"/>
    <origin xyz="-0.162635 -0.162635 0.02" rpy="0 0 0"/>
  </joint>
  <link name="rotor_front_right">
  </link>
  <joint name="rotor_front_right_mount" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_front_right"/>
    <origin xyz="0.162635 -0.162635 0.02" rpy="0 0 0"/>
  </joint>
  <link name="aux_x">
    <visual>
      <geometry><cylinder radius="0.1" length="0.01"/></geometry>
      <material name="aux_orange"><color rgba="1.0 0.5 0.0 0.8"/></material>
    </visual>
  </link>
  <joint name="aux_x_mount" type="fixed">
    <parent link="base_link"/>
    <child link="aux_x"/>
    <origin xyz="-0.25 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="aux_y">
    <visual>
      <geometry><cylinder radius="0.1" length="0.01"/></geometry>
      <material name="aux_orange"><color rgba="1.0 0.5 0.0 0.8"/></material>
    </visual>
  </link>
  <joint name="aux_y_mount" type="fixed">
    <parent link="base_link"/>
    <child link="aux_y"/>
    <origin xyz="0 -0.25 0" rpy="-1.5707963267948966 0 0"/>
  </joint>
  <!-- End-effector: light rigid rod to the tip at body [0, 0.5, 0] m; its 0.05 kg mass is at the tool tip. -->
  <link name="tool">
    <inertial>
      <origin xyz="0 0.5 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>
    </inertial>
    <visual>
      <origin xyz="0 0.25 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.008" length="0.5"/></geometry>
      <material name="tool_steel"><color rgba="0.6 0.6 0.7 1.0"/></material>
    </visual>
  </link>
  <joint name="tool_mount" type="fixed">
    <parent link="base_link"/>
    <child link="tool"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool_tip">
    <visual>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="tip_red"><color rgba="0.9 0.1 0.1 1.0"/></material>
    </visual>
  </link>
  <joint name="tool_tip_mount" type="fixed">
    <parent link="tool"/>
    <child link="tool_tip"/>
    <origin xyz="0 0.5 0" rpy="0 0 0"/>
  </joint>
</robot>
