<?xml version="1.0"?>
<!-- KUKA LWR4+ (7 DoF) from its published kinematic data: segments 0.31 / 0.40 / 0.39 /
     0.078 m, joint axes z, y, z, -y, z, y, z, limits +-170/120/170/120/170/120/170 deg,
     speed limits 110/110/128/128/204/184/184 deg/s, torque limits 176/176/100/100/100/38/38
     N m. Links are solid cylinders of plausible mass (about 14 kg in total). Each joint has
     a plant-internal PD controller (drake:controller_gains). Frame "tool0" is the flange. -->
<robot name="lwr4" xmlns:drake="http://drake.mit.edu">
  <link name="base">
    <inertial><origin xyz="0 0 0.0550"/><mass value="4.0"/><inertia ixx="0.01043" ixy="0" ixz="0" iyy="0.01043" iyz="0" izz="0.01280"/></inertial>
    <visual><origin xyz="0 0 0.0550"/><geometry><cylinder radius="0.08" length="0.11"/></geometry><material><color rgba="0.3 0.3 0.3 1"/></material></visual>
    <collision><origin xyz="0 0 0.0550"/><geometry><cylinder radius="0.0720" length="0.0880"/></geometry></collision>
  </link>
  <link name="link_1">
    <inertial><origin xyz="0 0 0.1000"/><mass value="2.7"/><inertia ixx="0.01231" ixy="0" ixz="0" iyy="0.01231" iyz="0" izz="0.00662"/></inertial>
    <visual><origin xyz="0 0 0.1000"/><geometry><cylinder radius="0.07" length="0.2"/></geometry><material><color rgba="1.0 0.45 0.0 1"/></material></visual>
    <collision><origin xyz="0 0 0.1000"/><geometry><cylinder radius="0.0630" length="0.1600"/></geometry></collision>
  </link>
  <joint name="joint_a1" type="revolute">
    <parent link="base"/><child link="link_1"/>
    <origin xyz="0 0 0.11"/><axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="1.9199" effort="176"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link_2">
    <inertial><origin xyz="0 0 0.1000"/><mass value="2.7"/><inertia ixx="0.01231" ixy="0" ixz="0" iyy="0.01231" iyz="0" izz="0.00662"/></inertial>
    <visual><origin xyz="0 0 0.1000"/><geometry><cylinder radius="0.07" length="0.2"/></geometry><material><color rgba="0.85 0.85 0.85 1"/></material></visual>
    <collision><origin xyz="0 0 0.1000"/><geometry><cylinder radius="0.0630" length="0.1600"/></geometry></collision>
  </link>
  <joint name="joint_a2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
    <limit lower="-2.09440" upper="2.09440" velocity="1.9199" effort="176"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link_3">
    <inertial><origin xyz="0 0 0.1000"/><mass value="2.5"/><inertia ixx="0.01097" ixy="0" ixz="0" iyy="0.01097" iyz="0" izz="0.00528"/></inertial>
    <visual><origin xyz="0 0 0.1000"/><geometry><cylinder radius="0.065" length="0.2"/></geometry><material><color rgba="1.0 0.45 0.0 1"/></material></visual>
    <collision><origin xyz="0 0 0.1000"/><geometry><cylinder radius="0.0585" length="0.1600"/></geometry></collision>
  </link>
  <joint name="joint_a3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="2.2340" effort="100"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link_4">
    <inertial><origin xyz="0 0 0.0950"/><mass value="2.5"/><inertia ixx="0.01016" ixy="0" ixz="0" iyy="0.01016" iyz="0" izz="0.00528"/></inertial>
    <visual><origin xyz="0 0 0.0950"/><geometry><cylinder radius="0.065" length="0.19"/></geometry><material><color rgba="0.85 0.85 0.85 1"/></material></visual>
    <collision><origin xyz="0 0 0.0950"/><geometry><cylinder radius="0.0585" length="0.1520"/></geometry></collision>
  </link>
  <joint name="joint_a4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 -1 0"/>
    <limit lower="-2.09440" upper="2.09440" velocity="2.2340" effort="100"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link_5">
    <inertial><origin xyz="0 0 0.1000"/><mass value="1.7"/><inertia ixx="0.00720" ixy="0" ixz="0" iyy="0.00720" iyz="0" izz="0.00306"/></inertial>
    <visual><origin xyz="0 0 0.1000"/><geometry><cylinder radius="0.06" length="0.2"/></geometry><material><color rgba="1.0 0.45 0.0 1"/></material></visual>
    <collision><origin xyz="0 0 0.1000"/><geometry><cylinder radius="0.0540" length="0.1600"/></geometry></collision>
  </link>
  <joint name="joint_a5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0 0 0.19"/><axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="3.5605" effort="100"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link_6">
    <inertial><origin xyz="0 0 0.0200"/><mass value="1.6"/><inertia ixx="0.00165" ixy="0" ixz="0" iyy="0.00165" iyz="0" izz="0.00288"/></inertial>
    <visual><origin xyz="0 0 0.0200"/><geometry><cylinder radius="0.06" length="0.04"/></geometry><material><color rgba="0.85 0.85 0.85 1"/></material></visual>
    <collision><origin xyz="0 0 0.0200"/><geometry><cylinder radius="0.0540" length="0.0320"/></geometry></collision>
  </link>
  <joint name="joint_a6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
    <limit lower="-2.09440" upper="2.09440" velocity="3.2114" effort="38"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link_7">
    <inertial><origin xyz="0 0 0.0390"/><mass value="0.3"/><inertia ixx="0.00027" ixy="0" ixz="0" iyy="0.00027" iyz="0" izz="0.00024"/></inertial>
    <visual><origin xyz="0 0 0.0390"/><geometry><cylinder radius="0.04" length="0.078"/></geometry><material><color rgba="1.0 0.45 0.0 1"/></material></visual>
    <collision><origin xyz="0 0 0.0390"/><geometry><cylinder radius="0.0360" length="0.0624"/></geometry></collision>
  </link>
  <joint name="joint_a7" type="revolute">
    <parent link="link_6"/><child link="link_7"/>
    <origin xyz="0 0 0.0"/><axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="3.2114" effort="38"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="tool0"/>
  <joint name="tool0_fixed" type="fixed"><parent link="link_7"/><child link="tool0"/><origin xyz="0 0 0.078"/></joint>
  <transmission name="joint_a1_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_a1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_a1_motor"><mechanicalReduction>1</mechanicalReduction><drake:controller_gains p="3000" d="150"/></actuator>
  </transmission>
  <transmission name="joint_a2_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_a2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_a2_motor"><mechanicalReduction>1</mechanicalReduction><drake:controller_gains p="3000" d="150"/></actuator>
  </transmission>
  <transmission name="joint_a3_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_a3"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_a3_motor"><mechanicalReduction>1</mechanicalReduction><drake:controller_gains p="2000" d="90"/></actuator>
  </transmission>
  <transmission name="joint_a4_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_a4"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_a4_motor"><mechanicalReduction>1</mechanicalReduction><drake:controller_gains p="2000" d="90"/></actuator>
  </transmission>
  <transmission name="joint_a5_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_a5"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_a5_motor"><mechanicalReduction>1</mechanicalReduction><drake:controller_gains p="1000" d="40"/></actuator>
  </transmission>
  <transmission name="joint_a6_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_a6"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_a6_motor"><mechanicalReduction>1</mechanicalReduction><drake:controller_gains p="600" d="25"/></actuator>
  </transmission>
  <transmission name="joint_a7_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_a7"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint_a7_motor"><mechanicalReduction>1</mechanicalReduction><drake:controller_gains p="400" d="15"/></actuator>
  </transmission>
  <drake:collision_filter_group name="arm_links">
    <drake:member link="base"/>
    <drake:member link="link_1"/>
    <drake:member link="link_2"/>
    <drake:member link="link_3"/>
    <drake:member link="link_4"/>
    <drake:member link="link_5"/>
    <drake:member link="link_6"/>
    <drake:member link="link_7"/>
    <drake:ignored_collision_filter_group name="arm_links"/>
  </drake:collision_filter_group>
</robot>
