<?xml version="1.0"?>
<!-- A vendor-style quadrotor URDF: one link, no rotor frames (as many simulator URDFs ship).
     1.8 kg, inertia diag(0.016, 0.016, 0.029) kg m^2 about the CoM (origin). The rotors are
     declared by placement in quad_io_single.toml, which adds their frames to the model. -->
<robot name="quad_single">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.016" ixy="0" ixz="0" iyy="0.016" iyz="0" izz="0.029"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <mesh filename="package://example-robot-data/robots/hector_description/meshes/quadrotor/quadrotor_base.dae"/>
      </geometry>
    </visual>
  </link>
</robot>
