<?xml version="1.0"?>
<!-- Planar 3R arm of the paper's fan-blade experiment: links 2.0, 1.5, 1.0 m, revolute about z.
     Velocity limits from the paper (after the FANUC M-1000iA): 1.75, 1.57, 1.0 rad/s.
     Acceleration limits have no URDF field: they live in the scene file. -->
<robot name="planar_3r">
  <material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="orange"><color rgba="0.95 0.5 0.1 1"/></material>

  <link name="base_link">
    <visual><geometry><cylinder radius="0.15" length="0.1"/></geometry><material name="grey"/></visual>
  </link>
  <link name="link1">
    <visual><origin xyz="1.0 0 0" rpy="0 0 0"/><geometry><box size="2.0 0.12 0.08"/></geometry><material name="orange"/></visual>
  </link>
  <link name="link2">
    <visual><origin xyz="0.75 0 0" rpy="0 0 0"/><geometry><box size="1.5 0.10 0.08"/></geometry><material name="grey"/></visual>
  </link>
  <link name="link3">
    <visual><origin xyz="0.5 0 0" rpy="0 0 0"/><geometry><box size="1.0 0.08 0.08"/></geometry><material name="orange"/></visual>
  </link>
  <link name="tcp"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="1.75" effort="1000"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="2.0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="1.57" effort="1000"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="1.5 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="1.0" effort="1000"/>
  </joint>
  <joint name="tcp_joint" type="fixed">
    <parent link="link3"/><child link="tcp"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
