<?xml version="1.0"?>
<!-- Staubli RX60 (standard arm), written for zenarm from reference/rx60.md:
     d1 = 341, d2 = 49, a2 = 290, d4 = 310 mm. The chain ends at the wrist centre,
     like the thesis's DK (the real flange is about 65 mm further: add it as a tool). -->
<robot name="staubli_rx60">
  <link name="base_link"/>
  <link name="link_1"/>
  <link name="link_2"/>
  <link name="link_3"/>
  <link name="link_4"/>
  <link name="link_5"/>
  <link name="link_6"/>
  <link name="wrist_centre"/>
  <joint name="J1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803191" upper="2.792526803191" effort="100" velocity="5.009094953224"/>
  </joint>
  <joint name="J2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0 0.341" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.225294796293" upper="2.225294796293" effort="100" velocity="5.009094953224"/>
  </joint>
  <joint name="J3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0.049 0.290" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.347467843932" upper="2.347467843932" effort="100" velocity="5.567600313862"/>
  </joint>
  <joint name="J4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.712388980385" upper="4.712388980385" effort="100" velocity="7.155849933177"/>
  </joint>
  <joint name="J5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 0.310" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.911135530934" upper="2.103121748653" effort="100" velocity="5.585053606382"/>
  </joint>
  <joint name="J6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.712388980385" upper="4.712388980385" effort="100" velocity="12.217304763960"/>
  </joint>
  <joint name="wrist_centre_fixed" type="fixed">
    <parent link="link_6"/>
    <child link="wrist_centre"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
