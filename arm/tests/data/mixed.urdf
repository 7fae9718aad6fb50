<?xml version="1.0"?>
<!-- A test arm (made up for vcc-arm's tests): joint 3 is prismatic along x, a fixed joint with a
     massive link sits between joints 2 and 3, joint 4 turns about a skew axis, joints 5 and 6 about
     -x and -z, a box is fixed to link 1 off the chain, the tip `tool` is not the last link (a
     `camera` hangs past it), and a pedestal is fixed to the base. -->
<robot name="mixed">
  <link name="base_link"/>
  <link name="pedestal">
    <inertial><origin xyz="0 0 -0.2"/><mass value="20"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
  <joint name="pedestal_joint" type="fixed">
    <parent link="base_link"/><child link="pedestal"/>
  </joint>
  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="l1"/>
    <origin xyz="0.02 -0.01 0.1" rpy="0.05 -0.03 0.3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="120" velocity="2"/>
    <dynamics damping="0.5" friction="1.5"/>
  </joint>
  <link name="l1">
    <inertial><origin xyz="0.01 0.02 0.08" rpy="0.2 0.1 -0.4"/><mass value="2.0"/>
      <inertia ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.025" iyz="0.0015" izz="0.015"/></inertial>
  </link>
  <link name="box">
    <inertial><origin xyz="0.0 0.03 0.0"/><mass value="0.4"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.0015"/></inertial>
  </link>
  <joint name="box_joint" type="fixed">
    <parent link="l1"/><child link="box"/>
    <origin xyz="-0.05 0.0 0.1" rpy="0 0.3 0"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0.05 0 0.2" rpy="0.1 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2.5" effort="100" velocity="2"/>
  </joint>
  <link name="l2">
    <inertial><origin xyz="0.15 0.0 0.01" rpy="0 0 0"/><mass value="3.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0.001" iyy="0.05" iyz="0" izz="0.05"/></inertial>
  </link>
  <joint name="mid_fixed" type="fixed">
    <parent link="l2"/><child link="l2b"/>
    <origin xyz="0.3 0 0" rpy="0 0.2 0"/>
  </joint>
  <link name="l2b">
    <inertial><origin xyz="0.02 0 0" rpy="0 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0008" iyz="0" izz="0.0008"/></inertial>
  </link>
  <joint name="j3" type="prismatic">
    <parent link="l2b"/><child link="l3"/>
    <origin xyz="0.05 0.02 0" rpy="0 0 0.1"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="0.3" effort="400" velocity="0.5"/>
    <dynamics damping="2.0"/>
  </joint>
  <link name="l3">
    <inertial><origin xyz="0.1 0.0 0.0"/><mass value="1.2"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.006"/></inertial>
  </link>
  <joint name="j4" type="revolute">
    <parent link="l3"/><child link="l4"/>
    <origin xyz="0.2 0 0.01" rpy="0 0 0"/>
    <axis xyz="0.3 -0.4 0.8660254037844386"/>
    <limit lower="-3" upper="3" effort="30" velocity="3"/>
  </joint>
  <link name="l4">
    <inertial><origin xyz="0.0 0.01 0.05"/><mass value="0.8"/>
      <inertia ixx="0.001" ixy="0.0001" ixz="0" iyy="0.001" iyz="0" izz="0.0006"/></inertial>
  </link>
  <joint name="j5" type="revolute">
    <parent link="l4"/><child link="l5"/>
    <origin xyz="0 0 0.1" rpy="1.5707963267948966 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-3" upper="3" effort="30" velocity="3"/>
  </joint>
  <link name="l5">
    <inertial><origin xyz="0.0 0.0 0.03"/><mass value="0.6"/>
      <inertia ixx="0.0006" ixy="0" ixz="0" iyy="0.0006" iyz="0" izz="0.0004"/></inertial>
  </link>
  <joint name="j6" type="revolute">
    <parent link="l5"/><child link="l6"/>
    <origin xyz="0 0.0 0.08" rpy="0 -0.5 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3" upper="3" effort="20" velocity="4"/>
  </joint>
  <link name="l6">
    <inertial><origin xyz="0.0 0.0 0.01"/><mass value="0.2"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.00015"/></inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="l6"/><child link="tool"/>
    <origin xyz="0.01 0 0.05" rpy="0 0 0.7"/>
  </joint>
  <link name="tool">
    <inertial><origin xyz="0.0 0.0 0.02"/><mass value="0.25"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0001"/></inertial>
  </link>
  <joint name="camera_joint" type="fixed">
    <parent link="tool"/><child link="camera"/>
    <origin xyz="0.03 0 0.04" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="camera">
    <inertial><origin xyz="0.0 0.0 0.01"/><mass value="0.3"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0002"/></inertial>
  </link>
</robot>
