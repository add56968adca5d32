<?xml version="1.0"?>
<!-- FANUC LR Mate 200iD/7L-class 6-DoF arm, primitive geometry. See README.md in this folder
     for where every number comes from. Units: m, kg, kg m^2, rad, rad/s, N m. -->
<robot name="lrmate200id7l">
  <material name="fanuc_yellow"><color rgba="0.98 0.78 0.0 1"/></material>
  <material name="dark_grey"><color rgba="0.25 0.25 0.25 1"/></material>
  <material name="flange_grey"><color rgba="0.6 0.6 0.62 1"/></material>

  <!-- links -->
  <link name="base_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0845" rpy="0 0 0"/>
      <mass value="8.0"/>
      <inertia ixx="0.0431073" ixy="0.0" ixz="0.0" iyy="0.0457073" iyz="0.0" izz="0.0507333"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0845" rpy="0 0 0"/>
      <geometry><box size="0.2 0.19 0.169"/></geometry>
      <material name="dark_grey"/>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.0845" rpy="0 0 0"/>
      <geometry><box size="0.2 0.19 0.169"/></geometry>
    </collision>
  </link>
  <link name="link_1">
    <inertial>
      <origin xyz="0.02277 0.0 -0.0435681" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.0315638" ixy="0.0" ixz="-0.00496022" iyy="0.0264273" iyz="0.0" izz="0.0258369"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.085" length="0.16"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual>
      <origin xyz="0.05 0.0 0.0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.064" length="0.236"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 -0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.085" length="0.16"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.05 0.0 0.0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.064" length="0.236"/></geometry>
    </collision>
  </link>
  <link name="link_2">
    <inertial>
      <origin xyz="0.0 0.0 0.183241" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.129791" ixy="0.0" ixz="0.0" iyy="0.125254" iyz="0.0" izz="0.0132015"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.066" length="0.228"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual>
      <origin xyz="0.0 0.0 0.22" rpy="0 0 0"/>
      <geometry><box size="0.12 0.1 0.44"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual>
      <origin xyz="0.0 0.0 0.44" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.051" length="0.18"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.066" length="0.228"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0 0.0 0.22" rpy="0 0 0"/>
      <geometry><box size="0.12 0.1 0.44"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0 0.0 0.44" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.051" length="0.18"/></geometry>
    </collision>
  </link>
  <link name="link_3">
    <inertial>
      <origin xyz="0.0065 0.0 0.017" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.009661" ixy="0.0" ixz="0.0" iyy="0.0114032" iyz="0.0" izz="0.0115422"/>
    </inertial>
    <visual>
      <origin xyz="0.0065 0.0 0.017" rpy="0 0 0"/>
      <geometry><box size="0.163 0.14 0.138"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <collision>
      <origin xyz="0.0065 0.0 0.017" rpy="0 0 0"/>
      <geometry><box size="0.163 0.14 0.138"/></geometry>
    </collision>
  </link>
  <link name="link_4">
    <inertial>
      <origin xyz="0.290665 0.0 0.00227698" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.002955" ixy="0.0" ixz="-0.000573047" iyy="0.0261223" iyz="0.0" izz="0.0259383"/>
    </inertial>
    <visual>
      <origin xyz="0.23 0.0 0.0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.28"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual>
      <origin xyz="0.4165 0.0 0.007" rpy="0 0 0"/>
      <geometry><box size="0.093 0.1 0.114"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <collision>
      <origin xyz="0.23 0.0 0.0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.28"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.4165 0.0 0.007" rpy="0 0 0"/>
      <geometry><box size="0.093 0.1 0.114"/></geometry>
    </collision>
  </link>
  <link name="link_5">
    <inertial>
      <origin xyz="0.0179544 0.0 0.0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.000915712" ixy="0.0" ixz="0.0" iyy="0.00126071" iyz="0.0" izz="0.00125766"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.043" length="0.074"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual>
      <origin xyz="0.037 0.0 0.0" rpy="0 0 0"/>
      <geometry><box size="0.074 0.074 0.074"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.043" length="0.074"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.037 0.0 0.0" rpy="0 0 0"/>
      <geometry><box size="0.074 0.074 0.074"/></geometry>
    </collision>
  </link>
  <link name="link_6">
    <inertial>
      <origin xyz="-0.003 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="4e-05" ixy="0.0" ixz="0.0" iyy="2.06e-05" iyz="0.0" izz="2.06e-05"/>
    </inertial>
    <visual>
      <origin xyz="-0.003 0.0 0.0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.006"/></geometry>
      <material name="flange_grey"/>
    </visual>
    <collision>
      <origin xyz="-0.003 0.0 0.0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.006"/></geometry>
    </collision>
  </link>
  <link name="flange">
    <!-- frame only: 1 g and a tiny inertia so PyBullet does not default to 1 kg -->
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="tool0">
    <!-- frame only: 1 g and a tiny inertia so PyBullet does not default to 1 kg -->
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="gripper">
    <inertial>
      <origin xyz="0.0 0.0 0.03" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.000204" ixy="0.0" ixz="0.0" iyy="0.00028" iyz="0.0" izz="0.000144"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.06 0.04 0.04"/></geometry>
      <material name="dark_grey"/>
    </visual>
    <visual>
      <origin xyz="0.025 0.0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.06"/></geometry>
      <material name="dark_grey"/>
    </visual>
    <visual>
      <origin xyz="-0.025 0.0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.06"/></geometry>
      <material name="dark_grey"/>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.06 0.04 0.04"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.025 0.0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.025 0.0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.06"/></geometry>
    </collision>
  </link>
  <link name="tcp">
    <!-- frame only: 1 g and a tiny inertia so PyBullet does not default to 1 kg -->
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>

  <!-- joints -->
  <!-- joint_1: -170 .. 170 deg, 370 deg/s -->
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.33" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="100" velocity="6.457718232379019"/>
  </joint>
  <!-- joint_2: -100 .. 145 deg, 310 deg/s -->
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.7453292519943295" upper="2.530727415391778" effort="100" velocity="5.410520681182422"/>
  </joint>
  <!-- joint_3: -70 .. 213 deg, 410 deg/s -->
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 0.44" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.2217304763960306" upper="3.717551306747922" effort="60" velocity="7.155849933176751"/>
  </joint>
  <!-- joint_4: -190 .. 190 deg, 550 deg/s -->
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 0.035" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-3.3161255787892263" upper="3.3161255787892263" effort="20" velocity="9.599310885968812"/>
  </joint>
  <!-- joint_5: -125 .. 125 deg, 545 deg/s -->
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.42 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.181661564992912" upper="2.181661564992912" effort="15" velocity="9.512044423369096"/>
  </joint>
  <!-- joint_6: -360 .. 360 deg, 1000 deg/s -->
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.08 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="10" velocity="17.453292519943297"/>
  </joint>
  <joint name="joint_6-flange" type="fixed">
    <parent link="link_6"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <!-- tool0 +z points along flange +x -->
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="3.141592653589793 -1.5707963267948966 0"/>
  </joint>
  <joint name="tool0-gripper" type="fixed">
    <parent link="tool0"/>
    <child link="gripper"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <!-- tcp: 0.10 m along tool0 +z, midway between the finger tips -->
  <joint name="gripper-tcp" type="fixed">
    <parent link="gripper"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
  </joint>
</robot>
