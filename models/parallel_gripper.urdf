<?xml version="1.0"?>
<!-- A parallel two-finger gripper with prismatic fingers (0.7 kg in total).
     Frame "palm" is welded to the arm's flange; frame "grasp" (the wrist/hand frame of the
     paper, section 3) lies between the pads: z is the approach direction (out of the palm),
     y the closing axis, x along the pads. Each finger's joint position is the distance from
     the grasp frame's x-z plane to its pad surface (0 = closed, 0.1 = fully open).
     Each pad is a column of four small spheres along x (point contact), so that a gripped
     cylinder cannot pivot about the closing axis. A closed command puts the finger target
     3.5 cm inside the object, so each pad presses with about 1000 N/m x 0.035 m = 35 N
     (below the 40 N effort limit, so the fingers stay centred on the object). -->
<robot name="parallel_gripper" xmlns:drake="http://drake.mit.edu">
  <link name="palm">
    <inertial><origin xyz="0 0 0.03"/><mass value="0.5"/>
      <inertia ixx="0.00080" ixy="0" ixz="0" iyy="0.00060" iyz="0" izz="0.00100"/></inertial>
    <visual><origin xyz="0 0 0.03"/><geometry><box size="0.08 0.18 0.06"/></geometry>
      <material><color rgba="0.2 0.2 0.25 1"/></material></visual>
    <collision><origin xyz="0 0 0.03"/><geometry><box size="0.08 0.18 0.06"/></geometry></collision>
  </link>
  <link name="grasp"/>
  <joint name="grasp_fixed" type="fixed">
    <parent link="palm"/><child link="grasp"/><origin xyz="0 0 0.16"/>
  </joint>
  <!-- Finger frames sit on the grasp frame's x-z plane and slide along +y / -y. -->
  <link name="left_finger">
    <inertial><origin xyz="0 0.008 0"/><mass value="0.1"/>
      <inertia ixx="0.00005" ixy="0" ixz="0" iyy="0.00005" iyz="0" izz="0.00002"/></inertial>
    <visual><origin xyz="0 0.016 -0.05"/><geometry><box size="0.04 0.012 0.14"/></geometry>
      <material><color rgba="0.6 0.6 0.65 1"/></material></visual>
    <collision name="left_pad_1"><origin xyz="-0.015 0.005 0"/><geometry><sphere radius="0.005"/></geometry>
      <drake:proximity_properties><drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>
        <drake:point_contact_stiffness value="20000"/><drake:relaxation_time value="0.002"/></drake:proximity_properties></collision>
    <collision name="left_pad_2"><origin xyz="-0.005 0.005 0"/><geometry><sphere radius="0.005"/></geometry>
      <drake:proximity_properties><drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>
        <drake:point_contact_stiffness value="20000"/><drake:relaxation_time value="0.002"/></drake:proximity_properties></collision>
    <collision name="left_pad_3"><origin xyz="0.005 0.005 0"/><geometry><sphere radius="0.005"/></geometry>
      <drake:proximity_properties><drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>
        <drake:point_contact_stiffness value="20000"/><drake:relaxation_time value="0.002"/></drake:proximity_properties></collision>
    <collision name="left_pad_4"><origin xyz="0.015 0.005 0"/><geometry><sphere radius="0.005"/></geometry>
      <drake:proximity_properties><drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>
        <drake:point_contact_stiffness value="20000"/><drake:relaxation_time value="0.002"/></drake:proximity_properties></collision>
  </link>
  <link name="right_finger">
    <inertial><origin xyz="0 -0.008 0"/><mass value="0.1"/>
      <inertia ixx="0.00005" ixy="0" ixz="0" iyy="0.00005" iyz="0" izz="0.00002"/></inertial>
    <visual><origin xyz="0 -0.016 -0.05"/><geometry><box size="0.04 0.012 0.14"/></geometry>
      <material><color rgba="0.6 0.6 0.65 1"/></material></visual>
    <collision name="right_pad_1"><origin xyz="-0.015 -0.005 0"/><geometry><sphere radius="0.005"/></geometry>
      <drake:proximity_properties><drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>
        <drake:point_contact_stiffness value="20000"/><drake:relaxation_time value="0.002"/></drake:proximity_properties></collision>
    <collision name="right_pad_2"><origin xyz="-0.005 -0.005 0"/><geometry><sphere radius="0.005"/></geometry>
      <drake:proximity_properties><drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>
        <drake:point_contact_stiffness value="20000"/><drake:relaxation_time value="0.002"/></drake:proximity_properties></collision>
    <collision name="right_pad_3"><origin xyz="0.005 -0.005 0"/><geometry><sphere radius="0.005"/></geometry>
      <drake:proximity_properties><drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>
        <drake:point_contact_stiffness value="20000"/><drake:relaxation_time value="0.002"/></drake:proximity_properties></collision>
    <collision name="right_pad_4"><origin xyz="0.015 -0.005 0"/><geometry><sphere radius="0.005"/></geometry>
      <drake:proximity_properties><drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>
        <drake:point_contact_stiffness value="20000"/><drake:relaxation_time value="0.002"/></drake:proximity_properties></collision>
  </link>
  <joint name="left_finger_slider" type="prismatic">
    <parent link="grasp"/><child link="left_finger"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.1" velocity="0.3" effort="40"/><dynamics damping="2.0"/>
  </joint>
  <joint name="right_finger_slider" type="prismatic">
    <parent link="grasp"/><child link="right_finger"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.1" velocity="0.3" effort="40"/><dynamics damping="2.0"/>
  </joint>
  <transmission name="left_finger_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="left_finger_slider"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="left_finger_motor"><mechanicalReduction>1</mechanicalReduction><drake:controller_gains p="1000" d="40"/></actuator>
  </transmission>
  <transmission name="right_finger_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="right_finger_slider"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="right_finger_motor"><mechanicalReduction>1</mechanicalReduction><drake:controller_gains p="1000" d="40"/></actuator>
  </transmission>
</robot>
