<?xml version="1.0"?>
<!-- tgpo's own Unitree Aliengo description, written from the numbers of
     shared/reference/aliengo/PARAMETERS.md (unitree_ros fc15975b, BSD-3-Clause).
     One body per moving link: the imu and hip rotors are folded into the trunk, each thigh rotor
     into its hip, each calf rotor into its thigh, each foot into its calf (PARAMETERS.md section 3).
     Collision primitives only. The root link is the trunk (rapier3d-urdf would drop an empty base).
     Limits: hip +-70 deg, thigh -120..240 deg (Table 1; a full turn, so rapier cannot enforce it
     and tgpo clips the thigh target instead), calf -159..-37 deg; velocity and effort as Table 1.
     Total mass 24.937 kg. -->
<robot name="aliengo">
  <link name="trunk">
    <inertial>
      <origin xyz="0.008390 0.003655 0.000260" rpy="0 0 0"/>
      <mass value="12.229"/>
      <inertia ixx="0.0541269" ixy="0.00168478" ixz="0.000234601" iyy="0.258761" iyz="0.000119199" izz="0.284396"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.647 0.15 0.112"/></geometry>
    </collision>
  </link>

  <joint name="FR_hip_joint" type="revolute">
    <parent link="trunk"/>
    <child link="FR_hip"/>
    <origin xyz="0.2407 -0.051 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.2217304764" upper="1.2217304764" effort="35.278" velocity="20"/>
  </joint>
  <link name="FR_hip">
    <inertial>
      <origin xyz="-0.020676 -0.016144 -0.000014" rpy="0 0 0"/>
      <mass value="2.139"/>
      <inertia ixx="0.00255931" ixy="0.000642293" ixz="1.89972e-06" iyy="0.00413157" iyz="-1.25409e-06" izz="0.00432771"/>
    </inertial>
    <collision>
      <origin xyz="0 -0.083 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder length="0.0418" radius="0.046"/></geometry>
    </collision>
  </link>
  <joint name="FR_thigh_joint" type="revolute">
    <parent link="FR_hip"/>
    <child link="FR_thigh"/>
    <origin xyz="0 -0.0868 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951024" upper="4.1887902048" effort="35.278" velocity="20"/>
  </joint>
  <link name="FR_thigh">
    <inertial>
      <origin xyz="-0.004647 0.020282 -0.039947" rpy="0 0 0"/>
      <mass value="0.771"/>
      <inertia ixx="0.00557799" ixy="-6.90628e-05" ixz="-0.00034844" iyy="0.00473443" iyz="-0.000614508" izz="0.00149356"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.125" rpy="0 1.5707963268 0"/>
      <geometry><box size="0.25 0.0374 0.043"/></geometry>
    </collision>
  </link>
  <joint name="FR_calf_joint" type="revolute">
    <parent link="FR_thigh"/>
    <child link="FR_calf"/>
    <origin xyz="0 0 -0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.775073510670984" upper="-0.6457718232379019" effort="44.4" velocity="15.89"/>
  </joint>
  <link name="FR_calf">
    <inertial>
      <origin xyz="0.002156 0.000049 -0.166671" rpy="0 0 0"/>
      <mass value="0.267"/>
      <inertia ixx="0.00268351" ixy="3.08501e-08" ixz="-8.14723e-06" iyy="0.00269606" iyz="-8.30983e-07" izz="5.47969e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.125" rpy="0 1.5707963268 0"/>
      <geometry><box size="0.25 0.0208 0.016"/></geometry>
    </collision>
    <!-- the foot: a sphere at the calf's end -->
    <collision name="FR_foot">
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><sphere radius="0.0265"/></geometry>
    </collision>
  </link>

  <joint name="FL_hip_joint" type="revolute">
    <parent link="trunk"/>
    <child link="FL_hip"/>
    <origin xyz="0.2407 0.051 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.2217304764" upper="1.2217304764" effort="35.278" velocity="20"/>
  </joint>
  <link name="FL_hip">
    <inertial>
      <origin xyz="-0.020676 0.016144 -0.000014" rpy="0 0 0"/>
      <mass value="2.139"/>
      <inertia ixx="0.00255931" ixy="-0.000642293" ixz="1.89972e-06" iyy="0.00413157" iyz="1.25409e-06" izz="0.00432771"/>
    </inertial>
    <collision>
      <origin xyz="0 0.083 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder length="0.0418" radius="0.046"/></geometry>
    </collision>
  </link>
  <joint name="FL_thigh_joint" type="revolute">
    <parent link="FL_hip"/>
    <child link="FL_thigh"/>
    <origin xyz="0 0.0868 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951024" upper="4.1887902048" effort="35.278" velocity="20"/>
  </joint>
  <link name="FL_thigh">
    <inertial>
      <origin xyz="-0.004647 -0.020282 -0.039947" rpy="0 0 0"/>
      <mass value="0.771"/>
      <inertia ixx="0.00557799" ixy="6.90628e-05" ixz="-0.00034844" iyy="0.00473443" iyz="0.000614508" izz="0.00149356"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.125" rpy="0 1.5707963268 0"/>
      <geometry><box size="0.25 0.0374 0.043"/></geometry>
    </collision>
  </link>
  <joint name="FL_calf_joint" type="revolute">
    <parent link="FL_thigh"/>
    <child link="FL_calf"/>
    <origin xyz="0 0 -0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.775073510670984" upper="-0.6457718232379019" effort="44.4" velocity="15.89"/>
  </joint>
  <link name="FL_calf">
    <inertial>
      <origin xyz="0.002156 0.000049 -0.166671" rpy="0 0 0"/>
      <mass value="0.267"/>
      <inertia ixx="0.00268351" ixy="3.08501e-08" ixz="-8.14723e-06" iyy="0.00269606" iyz="-8.30983e-07" izz="5.47969e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.125" rpy="0 1.5707963268 0"/>
      <geometry><box size="0.25 0.0208 0.016"/></geometry>
    </collision>
    <!-- the foot: a sphere at the calf's end -->
    <collision name="FL_foot">
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><sphere radius="0.0265"/></geometry>
    </collision>
  </link>

  <joint name="RR_hip_joint" type="revolute">
    <parent link="trunk"/>
    <child link="RR_hip"/>
    <origin xyz="-0.2407 -0.051 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.2217304764" upper="1.2217304764" effort="35.278" velocity="20"/>
  </joint>
  <link name="RR_hip">
    <inertial>
      <origin xyz="0.020676 -0.016144 -0.000014" rpy="0 0 0"/>
      <mass value="2.139"/>
      <inertia ixx="0.00255931" ixy="-0.000642293" ixz="-1.89972e-06" iyy="0.00413157" iyz="-1.25409e-06" izz="0.00432771"/>
    </inertial>
    <collision>
      <origin xyz="0 -0.083 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder length="0.0418" radius="0.046"/></geometry>
    </collision>
  </link>
  <joint name="RR_thigh_joint" type="revolute">
    <parent link="RR_hip"/>
    <child link="RR_thigh"/>
    <origin xyz="0 -0.0868 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951024" upper="4.1887902048" effort="35.278" velocity="20"/>
  </joint>
  <link name="RR_thigh">
    <inertial>
      <origin xyz="-0.004647 0.020282 -0.039947" rpy="0 0 0"/>
      <mass value="0.771"/>
      <inertia ixx="0.00557799" ixy="-6.90628e-05" ixz="-0.00034844" iyy="0.00473443" iyz="-0.000614508" izz="0.00149356"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.125" rpy="0 1.5707963268 0"/>
      <geometry><box size="0.25 0.0374 0.043"/></geometry>
    </collision>
  </link>
  <joint name="RR_calf_joint" type="revolute">
    <parent link="RR_thigh"/>
    <child link="RR_calf"/>
    <origin xyz="0 0 -0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.775073510670984" upper="-0.6457718232379019" effort="44.4" velocity="15.89"/>
  </joint>
  <link name="RR_calf">
    <inertial>
      <origin xyz="0.002156 0.000049 -0.166671" rpy="0 0 0"/>
      <mass value="0.267"/>
      <inertia ixx="0.00268351" ixy="3.08501e-08" ixz="-8.14723e-06" iyy="0.00269606" iyz="-8.30983e-07" izz="5.47969e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.125" rpy="0 1.5707963268 0"/>
      <geometry><box size="0.25 0.0208 0.016"/></geometry>
    </collision>
    <!-- the foot: a sphere at the calf's end -->
    <collision name="RR_foot">
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><sphere radius="0.0265"/></geometry>
    </collision>
  </link>

  <joint name="RL_hip_joint" type="revolute">
    <parent link="trunk"/>
    <child link="RL_hip"/>
    <origin xyz="-0.2407 0.051 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.2217304764" upper="1.2217304764" effort="35.278" velocity="20"/>
  </joint>
  <link name="RL_hip">
    <inertial>
      <origin xyz="0.020676 0.016144 -0.000014" rpy="0 0 0"/>
      <mass value="2.139"/>
      <inertia ixx="0.00255931" ixy="0.000642293" ixz="-1.89972e-06" iyy="0.00413157" iyz="1.25409e-06" izz="0.00432771"/>
    </inertial>
    <collision>
      <origin xyz="0 0.083 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder length="0.0418" radius="0.046"/></geometry>
    </collision>
  </link>
  <joint name="RL_thigh_joint" type="revolute">
    <parent link="RL_hip"/>
    <child link="RL_thigh"/>
    <origin xyz="0 0.0868 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951024" upper="4.1887902048" effort="35.278" velocity="20"/>
  </joint>
  <link name="RL_thigh">
    <inertial>
      <origin xyz="-0.004647 -0.020282 -0.039947" rpy="0 0 0"/>
      <mass value="0.771"/>
      <inertia ixx="0.00557799" ixy="6.90628e-05" ixz="-0.00034844" iyy="0.00473443" iyz="0.000614508" izz="0.00149356"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.125" rpy="0 1.5707963268 0"/>
      <geometry><box size="0.25 0.0374 0.043"/></geometry>
    </collision>
  </link>
  <joint name="RL_calf_joint" type="revolute">
    <parent link="RL_thigh"/>
    <child link="RL_calf"/>
    <origin xyz="0 0 -0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.775073510670984" upper="-0.6457718232379019" effort="44.4" velocity="15.89"/>
  </joint>
  <link name="RL_calf">
    <inertial>
      <origin xyz="0.002156 0.000049 -0.166671" rpy="0 0 0"/>
      <mass value="0.267"/>
      <inertia ixx="0.00268351" ixy="3.08501e-08" ixz="-8.14723e-06" iyy="0.00269606" iyz="-8.30983e-07" izz="5.47969e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.125" rpy="0 1.5707963268 0"/>
      <geometry><box size="0.25 0.0208 0.016"/></geometry>
    </collision>
    <!-- the foot: a sphere at the calf's end -->
    <collision name="RL_foot">
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><sphere radius="0.0265"/></geometry>
    </collision>
  </link>
</robot>
