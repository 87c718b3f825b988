<?xml version="1.0"?>
<!--
  The two-link planar arm of Yan et al. (IJICS 2025), Table 1 and eq. (74):
  point masses m1 = m2 = 1 kg at the tips of links of length d1 = 0.8 m, d2 = 0.7 m.
  The arm moves in the vertical x-z plane; both joints turn about -y so that a positive
  angle lifts the link (q = 0 is horizontal) and gravity (-z) gives the cos terms of eq. (74).
  Point masses: zero rotational inertia, so M(q) equals eq. (74) exactly.
-->
<robot name="two_link">
  <link name="base_link"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.8 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.7 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1000" upper="1000" effort="1e9" velocity="1e9"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.8 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1000" upper="1000" effort="1e9" velocity="1e9"/>
  </joint>
</robot>
