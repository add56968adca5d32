<?xml version="1.0"?>
<!-- Static work table: one 1.2 m x 1.2 m x 0.04 m box top whose upper surface is the plane z = 0
     of the table's base frame, which is also its collision shape. Mass 0, so PyBullet treats it
     as static. See README.md. -->
<robot name="table">
  <material name="table_grey"><color rgba="0.55 0.55 0.52 1"/></material>
  <link name="table_top">
    <contact>
      <lateral_friction value="0.5"/>
    </contact>
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="1.2 1.2 0.04"/></geometry>
      <material name="table_grey"/>
    </visual>
    <!-- The top surface as a plane: a rope on it makes about a third fewer contact points than
         on the box, which makes a simulation step cheaper (see README.md). -->
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><plane normal="0 0 1"/></geometry>
    </collision>
  </link>
</robot>
