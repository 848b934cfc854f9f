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
    <!-- hector's airframe mesh has its four rotors in "+" layout at 0.263 m: turned by 45 deg
         and scaled by 0.860358 so they sit on this vehicle's "X" rotors (0.226274 m), the one
         set of legacy rotors drawn (playback draws no other disc for them); lowered so that
         their propeller plane (0.03 m in the mesh) is the rotor frames' plane (0.02 m) -->
    <visual>
      <origin xyz="0 0 -0.005811" rpy="0 0 0.7853981633974483"/>
      <geometry>
        <mesh filename="package://example-robot-data/robots/hector_description/meshes/quadrotor/quadrotor_base.dae" scale="0.860358 0.860358 0.860358"/>
      </geometry>
    </visual>
  </link>
</robot>
