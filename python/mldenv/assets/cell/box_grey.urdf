<?xml version="1.0"?>
<!-- Robot-1's goal: an open grey box, 0.4 x 0.3 m, 0.25 m high. Origin at the centre of its floor's underside. -->
<robot name="box_grey">
  <material name="grey"><color rgba="0.5 0.5 0.52 1"/></material>
  <link name="base">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <geometry><box size="0.4 0.3 0.01"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <geometry><box size="0.4 0.3 0.01"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.195 0 0.125" rpy="0 0 0"/>
      <geometry><box size="0.01 0.3 0.25"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.195 0 0.125" rpy="0 0 0"/>
      <geometry><box size="0.01 0.3 0.25"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.195 0 0.125" rpy="0 0 0"/>
      <geometry><box size="0.01 0.3 0.25"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="-0.195 0 0.125" rpy="0 0 0"/>
      <geometry><box size="0.01 0.3 0.25"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0.145 0.125" rpy="0 0 0"/>
      <geometry><box size="0.4 0.01 0.25"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.145 0.125" rpy="0 0 0"/>
      <geometry><box size="0.4 0.01 0.25"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 -0.145 0.125" rpy="0 0 0"/>
      <geometry><box size="0.4 0.01 0.25"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 -0.145 0.125" rpy="0 0 0"/>
      <geometry><box size="0.4 0.01 0.25"/></geometry>
    </collision>
  </link>
</robot>
