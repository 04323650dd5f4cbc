<?xml version="1.0"?>
<!-- The seeds' three-link planar arm: joints about z, unit links along x, the first joint
     offset by l0 = 0.5 m from the base. End-effector position
     r(q) = (l0 + c1 + c12 + c123, s1 + s12 + s123, 0). -->
<robot name="planar3">
  <link name="base_link">
    <visual><geometry><box size="0.2 0.2 0.05"/></geometry></visual>
  </link>
  <link name="link1">
    <inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.09" izz="0.09" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.5 0 0"/><geometry><box size="1 0.05 0.05"/></geometry></visual>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.09" izz="0.09" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.5 0 0"/><geometry><box size="1 0.05 0.05"/></geometry></visual>
  </link>
  <link name="link3">
    <inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.09" izz="0.09" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.5 0 0"/><geometry><box size="1 0.05 0.05"/></geometry></visual>
  </link>
  <link name="ee"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" velocity="10" effort="10"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" velocity="10" effort="10"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" velocity="10" effort="10"/>
  </joint>
  <joint name="ee_joint" type="fixed">
    <parent link="link3"/><child link="ee"/>
    <origin xyz="1 0 0"/>
  </joint>
</robot>
