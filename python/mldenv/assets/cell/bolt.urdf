<?xml version="1.0"?>
<!-- A bolt: 8 cm shaft (radius 1 cm) under a 1.2 cm head (radius 1.5 cm). Origin at the shaft's tip. -->
<robot name="bolt">
  <material name="zinc"><color rgba="0.75 0.75 0.7 1"/></material>
  <link name="base">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="2e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.08"/></geometry>
      <material name="zinc"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.08"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.086" rpy="0 0 0"/>
      <geometry><cylinder radius="0.015" length="0.012"/></geometry>
      <material name="zinc"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.086" rpy="0 0 0"/>
      <geometry><cylinder radius="0.015" length="0.012"/></geometry>
    </collision>
  </link>
</robot>
