<?xml version="1.0"?>
<!--
  A three-link planar arm in the vertical x-z plane, the paper's construction extended by one link:
  point masses at the link tips (1.0, 0.8, 0.5 kg; links 0.5, 0.4, 0.3 m), joints about -y so that
  q = 0 is horizontal and positive angles lift the arm.
-->
<robot name="three_link">
  <link name="base_link"/>
  <link name="link1">
    <inertial><origin xyz="0.5 0 0"/><mass value="1.0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.4 0 0"/><mass value="0.8"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <link name="link3">
    <inertial><origin xyz="0.3 0 0"/><mass value="0.5"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/><origin xyz="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-1000" upper="1000" effort="1e9" velocity="1e9"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/><origin xyz="0.5 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-1000" upper="1000" effort="1e9" velocity="1e9"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/><origin xyz="0.4 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-1000" upper="1000" effort="1e9" velocity="1e9"/>
  </joint>
</robot>
