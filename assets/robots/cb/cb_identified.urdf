<?xml version="1.0"?>
<robot name="cb">
  <link name="pelvis">
    <inertial>
      <origin xyz="-0.060555216 0.0 0.002073115" rpy="0 0 0"/>
      <mass value="15.367767314"/>
      <inertia ixx="0.125503433068" ixy="0.0" ixz="0.0" iyy="0.066593658363" iyz="0.0" izz="0.141895718203"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/pelvis.stl"/></geometry>
    </visual>
  </link>
  <link name="waist_yaw_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.000653333333" ixy="0.0" ixz="0.0" iyy="0.000653333333" iyz="0.0" izz="0.000653333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/waist_yaw_link.stl"/></geometry>
    </visual>
  </link>
  <link name="waist_roll_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.000653333333" ixy="0.0" ixz="0.0" iyy="0.000653333333" iyz="0.0" izz="0.000653333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/waist_roll_link.stl"/></geometry>
    </visual>
  </link>
  <link name="torso">
    <inertial>
      <origin xyz="-0.066225675 0.0 0.176575282" rpy="0 0 0"/>
      <mass value="24.558922217"/>
      <inertia ixx="0.479717613963" ixy="0.0" ixz="0.0" iyy="0.377388771394" iyz="0.0" izz="0.266054990679"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/torso.stl"/></geometry>
    </visual>
  </link>
  <link name="neck_yaw_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.000245" ixy="0.0" ixz="0.0" iyy="0.000245" iyz="0.0" izz="0.000245"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/neck_yaw_link.stl"/></geometry>
    </visual>
  </link>
  <link name="head">
    <inertial>
      <origin xyz="0.01 0.0 0.1" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.0164" ixy="0.0" ixz="0.0" iyy="0.0181" iyz="0.0" izz="0.0145"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/head.stl"/></geometry>
    </visual>
  </link>
  <link name="l_shoulder_pitch_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000408333333" ixy="0.0" ixz="0.0" iyy="0.000408333333" iyz="0.0" izz="0.000408333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_shoulder_pitch_link.stl"/></geometry>
    </visual>
  </link>
  <link name="l_shoulder_roll_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000408333333" ixy="0.0" ixz="0.0" iyy="0.000408333333" iyz="0.0" izz="0.000408333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_shoulder_roll_link.stl"/></geometry>
    </visual>
  </link>
  <link name="l_upper_arm">
    <inertial>
      <origin xyz="0.0 0.0 -0.12" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.01248" ixy="0.0" ixz="0.0" iyy="0.01248" iyz="0.0" izz="0.00144"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_upper_arm.stl"/></geometry>
    </visual>
  </link>
  <link name="l_forearm">
    <inertial>
      <origin xyz="0.0 0.0 -0.11" rpy="0 0 0"/>
      <mass value="1.1"/>
      <inertia ixx="0.006066041667" ixy="0.0" ixz="0.0" iyy="0.006066041667" iyz="0.0" izz="0.00067375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_forearm.stl"/></geometry>
    </visual>
  </link>
  <link name="l_wrist_yaw_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.000163333333" ixy="0.0" ixz="0.0" iyy="0.000163333333" iyz="0.0" izz="0.000163333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_wrist_yaw_link.stl"/></geometry>
    </visual>
  </link>
  <link name="l_wrist_pitch_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.000163333333" ixy="0.0" ixz="0.0" iyy="0.000163333333" iyz="0.0" izz="0.000163333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_wrist_pitch_link.stl"/></geometry>
    </visual>
  </link>
  <link name="l_hand">
    <inertial>
      <origin xyz="0.0 0.0 -0.06" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000693333333" ixy="0.0" ixz="0.0" iyy="0.00051" iyz="0.0" izz="0.000243333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_hand.stl"/></geometry>
    </visual>
  </link>
  <link name="r_shoulder_pitch_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000408333333" ixy="0.0" ixz="0.0" iyy="0.000408333333" iyz="0.0" izz="0.000408333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_shoulder_pitch_link.stl"/></geometry>
    </visual>
  </link>
  <link name="r_shoulder_roll_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000408333333" ixy="0.0" ixz="0.0" iyy="0.000408333333" iyz="0.0" izz="0.000408333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_shoulder_roll_link.stl"/></geometry>
    </visual>
  </link>
  <link name="r_upper_arm">
    <inertial>
      <origin xyz="0.0 0.0 -0.12" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.01248" ixy="0.0" ixz="0.0" iyy="0.01248" iyz="0.0" izz="0.00144"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_upper_arm.stl"/></geometry>
    </visual>
  </link>
  <link name="r_forearm">
    <inertial>
      <origin xyz="0.0 0.0 -0.11" rpy="0 0 0"/>
      <mass value="1.1"/>
      <inertia ixx="0.006066041667" ixy="0.0" ixz="0.0" iyy="0.006066041667" iyz="0.0" izz="0.00067375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_forearm.stl"/></geometry>
    </visual>
  </link>
  <link name="r_wrist_yaw_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.000163333333" ixy="0.0" ixz="0.0" iyy="0.000163333333" iyz="0.0" izz="0.000163333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_wrist_yaw_link.stl"/></geometry>
    </visual>
  </link>
  <link name="r_wrist_pitch_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.000163333333" ixy="0.0" ixz="0.0" iyy="0.000163333333" iyz="0.0" izz="0.000163333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_wrist_pitch_link.stl"/></geometry>
    </visual>
  </link>
  <link name="r_hand">
    <inertial>
      <origin xyz="0.0 0.0 -0.06" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000693333333" ixy="0.0" ixz="0.0" iyy="0.00051" iyz="0.0" izz="0.000243333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_hand.stl"/></geometry>
    </visual>
  </link>
  <link name="l_hip_yaw_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.000653333333" ixy="0.0" ixz="0.0" iyy="0.000653333333" iyz="0.0" izz="0.000653333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_hip_yaw_link.stl"/></geometry>
    </visual>
  </link>
  <link name="l_hip_roll_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00098" ixy="0.0" ixz="0.0" iyy="0.00098" iyz="0.0" izz="0.00098"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_hip_roll_link.stl"/></geometry>
    </visual>
  </link>
  <link name="l_thigh">
    <inertial>
      <origin xyz="-0.01620812 0.0 -0.084115143" rpy="0 0 0"/>
      <mass value="9.104235781"/>
      <inertia ixx="0.117748116105" ixy="0.0" ixz="0.0" iyy="0.117748116105" iyz="0.0" izz="0.016387624406"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_thigh.stl"/></geometry>
    </visual>
  </link>
  <link name="l_shank">
    <inertial>
      <origin xyz="-0.023066147 0.0 -0.070193867" rpy="0 0 0"/>
      <mass value="5.804791248"/>
      <inertia ixx="0.072789663587" ixy="0.0" ixz="0.0" iyy="0.072789663587" iyz="0.0" izz="0.005877351139"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_shank.stl"/></geometry>
    </visual>
  </link>
  <link name="l_ankle_pitch_link">
    <inertial>
      <origin xyz="0.006513441 0.0 -0.0" rpy="0 0 0"/>
      <mass value="1.588299494"/>
      <inertia ixx="0.001297111253" ixy="0.0" ixz="0.0" iyy="0.001297111253" iyz="0.0" izz="0.001297111253"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_ankle_pitch_link.stl"/></geometry>
    </visual>
  </link>
  <link name="l_foot">
    <inertial>
      <origin xyz="0.04 0.0 -0.045" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00116" ixy="0.0" ixz="0.0" iyy="0.00592" iyz="0.0" izz="0.00676"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_foot.stl"/></geometry>
    </visual>
  </link>
  <link name="l_sole">
    <inertial>
      <origin xyz="0.0 0.0 0.005" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="1.6833333e-05" ixy="0.0" ixz="0.0" iyy="9.6166667e-05" iyz="0.0" izz="0.000112666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/l_sole.stl"/></geometry>
    </visual>
  </link>
  <link name="r_hip_yaw_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.000653333333" ixy="0.0" ixz="0.0" iyy="0.000653333333" iyz="0.0" izz="0.000653333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_hip_yaw_link.stl"/></geometry>
    </visual>
  </link>
  <link name="r_hip_roll_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00098" ixy="0.0" ixz="0.0" iyy="0.00098" iyz="0.0" izz="0.00098"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_hip_roll_link.stl"/></geometry>
    </visual>
  </link>
  <link name="r_thigh">
    <inertial>
      <origin xyz="-0.01620812 0.0 -0.084115143" rpy="0 0 0"/>
      <mass value="9.104235781"/>
      <inertia ixx="0.117748116105" ixy="0.0" ixz="0.0" iyy="0.117748116105" iyz="0.0" izz="0.016387624406"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_thigh.stl"/></geometry>
    </visual>
  </link>
  <link name="r_shank">
    <inertial>
      <origin xyz="-0.023066147 0.0 -0.070193867" rpy="0 0 0"/>
      <mass value="5.804791248"/>
      <inertia ixx="0.072789663587" ixy="0.0" ixz="0.0" iyy="0.072789663587" iyz="0.0" izz="0.005877351139"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_shank.stl"/></geometry>
    </visual>
  </link>
  <link name="r_ankle_pitch_link">
    <inertial>
      <origin xyz="0.006513441 0.0 -0.0" rpy="0 0 0"/>
      <mass value="1.588299494"/>
      <inertia ixx="0.001297111253" ixy="0.0" ixz="0.0" iyy="0.001297111253" iyz="0.0" izz="0.001297111253"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_ankle_pitch_link.stl"/></geometry>
    </visual>
  </link>
  <link name="r_foot">
    <inertial>
      <origin xyz="0.04 0.0 -0.045" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00116" ixy="0.0" ixz="0.0" iyy="0.00592" iyz="0.0" izz="0.00676"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_foot.stl"/></geometry>
    </visual>
  </link>
  <link name="r_sole">
    <inertial>
      <origin xyz="0.0 0.0 0.005" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="1.6833333e-05" ixy="0.0" ixz="0.0" iyy="9.6166667e-05" iyz="0.0" izz="0.000112666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/r_sole.stl"/></geometry>
    </visual>
  </link>
  <joint name="waist_yaw" type="revolute">
    <parent link="pelvis"/>
    <child link="waist_yaw_link"/>
    <origin xyz="0.0 0.0 0.06" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.8" upper="0.8" effort="120.0" velocity="5.0"/>
  </joint>
  <joint name="waist_roll" type="revolute">
    <parent link="waist_yaw_link"/>
    <child link="waist_roll_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.5" upper="0.5" effort="200.0" velocity="5.0"/>
  </joint>
  <joint name="waist_pitch" type="revolute">
    <parent link="waist_roll_link"/>
    <child link="torso"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.5" upper="1.3" effort="250.0" velocity="5.0"/>
  </joint>
  <joint name="neck_yaw" type="revolute">
    <parent link="torso"/>
    <child link="neck_yaw_link"/>
    <origin xyz="0.0 0.0 0.42" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-1.2" upper="1.2" effort="20.0" velocity="6.0"/>
  </joint>
  <joint name="neck_pitch" type="revolute">
    <parent link="neck_yaw_link"/>
    <child link="head"/>
    <origin xyz="0.0 0.0 0.04" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.6" upper="0.8" effort="20.0" velocity="6.0"/>
  </joint>
  <joint name="l_shoulder_pitch" type="revolute">
    <parent link="torso"/>
    <child link="l_shoulder_pitch_link"/>
    <origin xyz="0.0 0.19 0.36" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-3.0" upper="1.0" effort="60.0" velocity="8.0"/>
  </joint>
  <joint name="l_shoulder_roll" type="revolute">
    <parent link="l_shoulder_pitch_link"/>
    <child link="l_shoulder_roll_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.2" upper="2.6" effort="60.0" velocity="8.0"/>
  </joint>
  <joint name="l_shoulder_yaw" type="revolute">
    <parent link="l_shoulder_roll_link"/>
    <child link="l_upper_arm"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-1.5" upper="1.5" effort="40.0" velocity="8.0"/>
  </joint>
  <joint name="l_elbow" type="revolute">
    <parent link="l_upper_arm"/>
    <child link="l_forearm"/>
    <origin xyz="0.0 0.0 -0.28" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-2.4" upper="0.0" effort="40.0" velocity="8.0"/>
  </joint>
  <joint name="l_wrist_yaw" type="revolute">
    <parent link="l_forearm"/>
    <child link="l_wrist_yaw_link"/>
    <origin xyz="0.0 0.0 -0.25" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-1.6" upper="1.6" effort="15.0" velocity="10.0"/>
  </joint>
  <joint name="l_wrist_pitch" type="revolute">
    <parent link="l_wrist_yaw_link"/>
    <child link="l_wrist_pitch_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-1.0" upper="1.0" effort="15.0" velocity="10.0"/>
  </joint>
  <joint name="l_wrist_roll" type="revolute">
    <parent link="l_wrist_pitch_link"/>
    <child link="l_hand"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.8" upper="0.8" effort="15.0" velocity="10.0"/>
  </joint>
  <joint name="r_shoulder_pitch" type="revolute">
    <parent link="torso"/>
    <child link="r_shoulder_pitch_link"/>
    <origin xyz="0.0 -0.19 0.36" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-3.0" upper="1.0" effort="60.0" velocity="8.0"/>
  </joint>
  <joint name="r_shoulder_roll" type="revolute">
    <parent link="r_shoulder_pitch_link"/>
    <child link="r_shoulder_roll_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-2.6" upper="0.2" effort="60.0" velocity="8.0"/>
  </joint>
  <joint name="r_shoulder_yaw" type="revolute">
    <parent link="r_shoulder_roll_link"/>
    <child link="r_upper_arm"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-1.5" upper="1.5" effort="40.0" velocity="8.0"/>
  </joint>
  <joint name="r_elbow" type="revolute">
    <parent link="r_upper_arm"/>
    <child link="r_forearm"/>
    <origin xyz="0.0 0.0 -0.28" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-2.4" upper="0.0" effort="40.0" velocity="8.0"/>
  </joint>
  <joint name="r_wrist_yaw" type="revolute">
    <parent link="r_forearm"/>
    <child link="r_wrist_yaw_link"/>
    <origin xyz="0.0 0.0 -0.25" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-1.6" upper="1.6" effort="15.0" velocity="10.0"/>
  </joint>
  <joint name="r_wrist_pitch" type="revolute">
    <parent link="r_wrist_yaw_link"/>
    <child link="r_wrist_pitch_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-1.0" upper="1.0" effort="15.0" velocity="10.0"/>
  </joint>
  <joint name="r_wrist_roll" type="revolute">
    <parent link="r_wrist_pitch_link"/>
    <child link="r_hand"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.8" upper="0.8" effort="15.0" velocity="10.0"/>
  </joint>
  <joint name="l_hip_yaw" type="revolute">
    <parent link="pelvis"/>
    <child link="l_hip_yaw_link"/>
    <origin xyz="0.0 0.09 -0.05" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.6" upper="0.8" effort="80.0" velocity="6.0"/>
  </joint>
  <joint name="l_hip_roll" type="revolute">
    <parent link="l_hip_yaw_link"/>
    <child link="l_hip_roll_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.4" upper="0.6" effort="180.0" velocity="6.0"/>
  </joint>
  <joint name="l_hip_pitch" type="revolute">
    <parent link="l_hip_roll_link"/>
    <child link="l_thigh"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-2.6" upper="0.5" effort="250.0" velocity="7.0"/>
  </joint>
  <joint name="l_knee" type="revolute">
    <parent link="l_thigh"/>
    <child link="l_shank"/>
    <origin xyz="0.0 0.0 -0.38" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="0.0" upper="2.4" effort="250.0" velocity="8.0"/>
  </joint>
  <joint name="l_ankle_pitch" type="revolute">
    <parent link="l_shank"/>
    <child link="l_ankle_pitch_link"/>
    <origin xyz="0.0 0.0 -0.38" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.95" upper="0.75" effort="160.0" velocity="8.0"/>
  </joint>
  <joint name="l_ankle_roll" type="revolute">
    <parent link="l_ankle_pitch_link"/>
    <child link="l_foot"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.4" upper="0.4" effort="120.0" velocity="8.0"/>
  </joint>
  <joint name="l_sole_fixed" type="fixed">
    <parent link="l_foot"/>
    <child link="l_sole"/>
    <origin xyz="0.04999999999999999 0.0 -0.07" rpy="0 0 0"/>
  </joint>
  <joint name="r_hip_yaw" type="revolute">
    <parent link="pelvis"/>
    <child link="r_hip_yaw_link"/>
    <origin xyz="0.0 -0.09 -0.05" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.8" upper="0.6" effort="80.0" velocity="6.0"/>
  </joint>
  <joint name="r_hip_roll" type="revolute">
    <parent link="r_hip_yaw_link"/>
    <child link="r_hip_roll_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.6" upper="0.4" effort="180.0" velocity="6.0"/>
  </joint>
  <joint name="r_hip_pitch" type="revolute">
    <parent link="r_hip_roll_link"/>
    <child link="r_thigh"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-2.6" upper="0.5" effort="250.0" velocity="7.0"/>
  </joint>
  <joint name="r_knee" type="revolute">
    <parent link="r_thigh"/>
    <child link="r_shank"/>
    <origin xyz="0.0 0.0 -0.38" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="0.0" upper="2.4" effort="250.0" velocity="8.0"/>
  </joint>
  <joint name="r_ankle_pitch" type="revolute">
    <parent link="r_shank"/>
    <child link="r_ankle_pitch_link"/>
    <origin xyz="0.0 0.0 -0.38" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.95" upper="0.75" effort="160.0" velocity="8.0"/>
  </joint>
  <joint name="r_ankle_roll" type="revolute">
    <parent link="r_ankle_pitch_link"/>
    <child link="r_foot"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.4" upper="0.4" effort="120.0" velocity="8.0"/>
  </joint>
  <joint name="r_sole_fixed" type="fixed">
    <parent link="r_foot"/>
    <child link="r_sole"/>
    <origin xyz="0.04999999999999999 0.0 -0.07" rpy="0 0 0"/>
  </joint>
</robot>
