<?xml version="1.0"?>
<!-- The shared work table: 1.2 x 0.8 m top at 0.75 m. Origin on the floor below its centre. -->
<robot name="table">
  <material name="wood"><color rgba="0.72 0.58 0.42 1"/></material>
  <link name="base">
    <inertial>
      <origin xyz="0 0 0.6" rpy="0 0 0"/>
      <mass value="20.0"/>
      <inertia ixx="2.0" ixy="0" ixz="0" iyy="2.0" iyz="0" izz="3.0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.73" rpy="0 0 0"/>
      <geometry><box size="1.2 0.8 0.04"/></geometry>
      <material name="wood"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.73" rpy="0 0 0"/>
      <geometry><box size="1.2 0.8 0.04"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.55 -0.35 0.355" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
      <material name="wood"/>
    </visual>
    <collision>
      <origin xyz="-0.55 -0.35 0.355" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.55 0.35 0.355" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
      <material name="wood"/>
    </visual>
    <collision>
      <origin xyz="-0.55 0.35 0.355" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.55 -0.35 0.355" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
      <material name="wood"/>
    </visual>
    <collision>
      <origin xyz="0.55 -0.35 0.355" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.55 0.35 0.355" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
      <material name="wood"/>
    </visual>
    <collision>
      <origin xyz="0.55 0.35 0.355" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
    </collision>
  </link>
</robot>
