<?xml version="1.0"?>
<!-- A "floating hand": six actuated joints (x, y, z slides, then rotations about z, y, x)
     that carry a gripper along a recorded or scripted human hand pose. The mount's links
     are weightless in effect (gravity is disabled on this model instance by the station),
     so its PD tracks the pose the way a person's arm does: compliantly (800 N/m, 40 N m/rad,
     within the range of a relaxed human arm), so that a bump yields instead of building up
     large contact forces. Frame "tool0" takes the gripper. -->
<robot name="floating_hand_mount" xmlns:drake="http://drake.mit.edu">
  <link name="mount_base"/>
  <link name="slide_x"><inertial><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="slide_y"><inertial><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="slide_z"><inertial><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="yaw"><inertial><mass value="0.2"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="pitch"><inertial><mass value="0.2"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="tool0"><inertial><mass value="0.2"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="x" type="prismatic"><parent link="mount_base"/><child link="slide_x"/><axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" velocity="3" effort="400"/></joint>
  <joint name="y" type="prismatic"><parent link="slide_x"/><child link="slide_y"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="3" effort="400"/></joint>
  <joint name="z" type="prismatic"><parent link="slide_y"/><child link="slide_z"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="3" effort="400"/></joint>
  <joint name="rz" type="revolute"><parent link="slide_z"/><child link="yaw"/><axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" velocity="6" effort="100"/></joint>
  <joint name="ry" type="revolute"><parent link="yaw"/><child link="pitch"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" velocity="6" effort="100"/></joint>
  <joint name="rx" type="revolute"><parent link="pitch"/><child link="tool0"/><axis xyz="1 0 0"/>
    <limit lower="-3.14" upper="3.14" velocity="6" effort="100"/></joint>
  <transmission name="x_t"><type>transmission_interface/SimpleTransmission</type><joint name="x"/><actuator name="x_m"><drake:controller_gains p="800" d="80"/></actuator></transmission>
  <transmission name="y_t"><type>transmission_interface/SimpleTransmission</type><joint name="y"/><actuator name="y_m"><drake:controller_gains p="800" d="80"/></actuator></transmission>
  <transmission name="z_t"><type>transmission_interface/SimpleTransmission</type><joint name="z"/><actuator name="z_m"><drake:controller_gains p="800" d="80"/></actuator></transmission>
  <transmission name="rz_t"><type>transmission_interface/SimpleTransmission</type><joint name="rz"/><actuator name="rz_m"><drake:controller_gains p="40" d="1.5"/></actuator></transmission>
  <transmission name="ry_t"><type>transmission_interface/SimpleTransmission</type><joint name="ry"/><actuator name="ry_m"><drake:controller_gains p="40" d="1.5"/></actuator></transmission>
  <transmission name="rx_t"><type>transmission_interface/SimpleTransmission</type><joint name="rx"/><actuator name="rx_m"><drake:controller_gains p="40" d="1.5"/></actuator></transmission>
</robot>
