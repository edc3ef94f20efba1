<?xml version="1.0"?>
<!-- A robot stand: 0.2 m radius pedestal, top at 0.75 m. Origin on the floor below its axis. -->
<robot name="stand">
  <material name="steel"><color rgba="0.3 0.3 0.32 1"/></material>
  <link name="base">
    <inertial>
      <origin xyz="0 0 0.375" rpy="0 0 0"/>
      <mass value="50.0"/>
      <inertia ixx="2.0" ixy="0" ixz="0" iyy="2.0" iyz="0" izz="1.0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.2" length="0.75"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.2" length="0.75"/></geometry>
    </collision>
  </link>
</robot>
