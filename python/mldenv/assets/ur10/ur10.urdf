<?xml version="1.0"?>
<!-- UR10, written for mldenv from the published UR10 kinematics (DH d1 0.1273, a2 -0.612,
     a3 -0.5723, d4 0.163941, d5 0.1157, d6 0.0922; shoulder offset 0.220941, elbow offset
     -0.1719), masses and joint limits. Link shapes are capsules (collision) and cylinders
     (visual) of about the real link radius. Joint frames follow the common UR10 URDF, so
     joint angles mean what they mean on the robot. -->
<robot name="ur10">
  <material name="grey"><color rgba="0.55 0.57 0.6 1"/></material>
  <material name="blue"><color rgba="0.2 0.4 0.75 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.17 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0102333" ixy="0" ixz="0" iyy="0.0102333" iyz="0" izz="0.0162"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.08"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.08"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.1273" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="330" velocity="2.16"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 0.11047 0" rpy="0 0 0"/>
      <mass value="7.778"/>
      <inertia ixx="0.042578" ixy="0" ixz="0" iyy="0.0218756" iyz="0" izz="0.042578"/>
    </inertial>
    <visual>
      <origin xyz="0 0.11047 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.075" length="0.220941"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0.11047 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.075" length="0.220941"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0.220941 0" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="330" velocity="2.16"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="0 0 0.306" rpy="0 0 0"/>
      <mass value="12.93"/>
      <inertia ixx="0.421754" ixy="0" ixz="0" iyy="0.421754" iyz="0" izz="0.0363656"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.306" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.612"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.306" rpy="0 0 0"/>
      <geometry><capsule radius="0.075" length="0.612"/></geometry>
    </collision>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 -0.1719 0.612" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="forearm_link">
    <inertial>
      <origin xyz="0 0 0.28615" rpy="0 0 0"/>
      <mass value="3.87"/>
      <inertia ixx="0.109111" ixy="0" ixz="0" iyy="0.109111" iyz="0" izz="0.006966"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.28615" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.5723"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.28615" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.5723"/></geometry>
    </collision>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="0 0 0.5723" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="54" velocity="3.2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 0.05745 0" rpy="0 0 0"/>
      <mass value="1.96"/>
      <inertia ixx="0.00338133" ixy="0" ixz="0" iyy="0.00245" iyz="0" izz="0.00338133"/>
    </inertial>
    <visual>
      <origin xyz="0 0.05745 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1149"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0.05745 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.05" length="0.1149"/></geometry>
    </collision>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0.114900 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="54" velocity="3.2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0 0.05785" rpy="0 0 0"/>
      <mass value="1.96"/>
      <inertia ixx="0.00341146" ixy="0" ixz="0" iyy="0.00341146" iyz="0" izz="0.00245"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05785" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1157"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05785" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.1157"/></geometry>
    </collision>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.1157" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="54" velocity="3.2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0.0461 0" rpy="0 0 0"/>
      <mass value="0.202"/>
      <inertia ixx="0.00024536" ixy="0" ixz="0" iyy="0.000204525" iyz="0" izz="0.00024536"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0461 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.0922"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0.0461 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.045" length="0.0922"/></geometry>
    </collision>
  </link>
  <joint name="tool0_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0.0922 0" rpy="-1.5707963267948966 0 0"/>
  </joint>
  <link name="tool0">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="3.33333e-08" ixy="0" ixz="0" iyy="3.33333e-08" iyz="0" izz="5e-08"/>
    </inertial>
  </link>
</robot>
