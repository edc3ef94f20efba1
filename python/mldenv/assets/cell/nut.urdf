<?xml version="1.0"?>
<!-- A nut: a 1.6 cm high disc of radius 1.8 cm. Origin at the centre of its underside. -->
<robot name="nut">
  <material name="brass"><color rgba="0.8 0.65 0.3 1"/></material>
  <link name="base">
    <inertial>
      <origin xyz="0 0 0.008" rpy="0 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="6e-06" ixy="0" ixz="0" iyy="6e-06" iyz="0" izz="1e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.008" rpy="0 0 0"/>
      <geometry><cylinder radius="0.018" length="0.016"/></geometry>
      <material name="brass"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.008" rpy="0 0 0"/>
      <geometry><cylinder radius="0.018" length="0.016"/></geometry>
    </collision>
  </link>
</robot>
