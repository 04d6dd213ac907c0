<mujoco model="cb">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic"/>
  <size memory="20M"/>
  <visual><global offwidth="1280" offheight="720"/></visual>
  <default>
    <geom contype="0" conaffinity="0" condim="3" friction="1.0 0.02 0.001" solref="0.008 1" solimp="0.95 0.99 0.001"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" contype="1" conaffinity="0" rgba="0.85 0.86 0.88 1"/>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <body name="pelvis" pos="0.0 0.0 0.0">
      <freejoint name="root"/>
      <inertial pos="-0.055 0.0 -0.025" mass="14.0" fullinertia="0.11095000000000002 0.10126666666666667 0.14898333333333336 0.0 -0.019250000000000003 0.0"/>
      <geom type="box" size="0.09 0.14 0.06" pos="0.0 0.0 0.0" name="pelvis_g0" contype="0" conaffinity="0" group="1" rgba="0.62 0.64 0.68 1.0"/>
      <geom type="box" size="0.08 0.11 0.025" pos="-0.06 0.0 -0.095" name="pelvis_g1" contype="0" conaffinity="3" group="0" rgba="0.25 0.27 0.3 1.0"/>
      <body name="waist_yaw_link" pos="0.0 0.0 0.06">
        <joint name="waist_yaw" axis="0.0 0.0 1.0" range="-0.8 0.8" armature="0.25" damping="0.5"/>
        <inertial pos="0.0 0.0 0.0" mass="0.8" fullinertia="0.0006533333333333335 0.0006533333333333335 0.0006533333333333335 0.0 0.0 0.0"/>
        <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="waist_yaw_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
        <body name="waist_roll_link" pos="0.0 0.0 0.0">
          <joint name="waist_roll" axis="1.0 0.0 0.0" range="-0.5 0.5" armature="0.5" damping="0.5"/>
          <inertial pos="0.0 0.0 0.0" mass="0.8" fullinertia="0.0006533333333333335 0.0006533333333333335 0.0006533333333333335 0.0 0.0 0.0"/>
          <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="waist_roll_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
          <body name="torso" pos="0.0 0.0 0.0">
            <joint name="waist_pitch" axis="0.0 1.0 0.0" range="-0.5 1.3" armature="0.5" damping="0.5"/>
            <inertial pos="-0.05929824561403509 0.0 0.14210526315789476" mass="28.5" fullinertia="0.5954236842105263 0.6588929824561404 0.4701359649122807 0.0 -0.1441578947368421 0.0"/>
            <geom type="box" size="0.1 0.15 0.18" pos="0.01 0.0 0.2" name="torso_g0" contype="0" conaffinity="1" group="0" rgba="0.62 0.64 0.68 1.0"/>
            <geom type="box" size="0.06 0.14 0.14" pos="-0.16 0.0 0.08" name="torso_g1" contype="0" conaffinity="1" group="0" rgba="0.93 0.55 0.14 1.0"/>
            <body name="neck_yaw_link" pos="0.0 0.0 0.42">
              <joint name="neck_yaw" axis="0.0 0.0 1.0" range="-1.2 1.2" armature="0.02" damping="0.5"/>
              <inertial pos="0.0 0.0 0.0" mass="0.3" fullinertia="0.000245 0.000245 0.000245 0.0 0.0 0.0"/>
              <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="neck_yaw_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
              <body name="head" pos="0.0 0.0 0.04">
                <joint name="neck_pitch" axis="0.0 1.0 0.0" range="-0.6 0.8" armature="0.02" damping="0.5"/>
                <inertial pos="0.01 0.0 0.1" mass="3.0" fullinertia="0.0164 0.0181 0.014499999999999999 0.0 0.0 0.0"/>
                <geom type="sphere" size="0.1" pos="0.01 0.0 0.1" name="head_g0" contype="0" conaffinity="1" group="0" rgba="0.62 0.64 0.68 1.0"/>
                <geom type="box" size="0.02 0.07 0.025" pos="0.1 0.0 0.11" name="head_g1" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
              </body>
            </body>
            <body name="l_shoulder_pitch_link" pos="0.0 0.19 0.36">
              <joint name="l_shoulder_pitch" axis="0.0 1.0 0.0" range="-3.0 1.0" armature="0.060000000000000005" damping="0.5"/>
              <inertial pos="0.0 0.0 0.0" mass="0.5" fullinertia="0.00040833333333333336 0.00040833333333333336 0.00040833333333333336 0.0 0.0 0.0"/>
              <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="l_shoulder_pitch_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
              <body name="l_shoulder_roll_link" pos="0.0 0.0 0.0">
                <joint name="l_shoulder_roll" axis="1.0 0.0 0.0" range="-0.2 2.6" armature="0.060000000000000005" damping="0.5"/>
                <inertial pos="0.0 0.0 0.0" mass="0.5" fullinertia="0.00040833333333333336 0.00040833333333333336 0.00040833333333333336 0.0 0.0 0.0"/>
                <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="l_shoulder_roll_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
                <body name="l_upper_arm" pos="0.0 0.0 0.0">
                  <joint name="l_shoulder_yaw" axis="0.0 0.0 1.0" range="-1.5 1.5" armature="0.060000000000000005" damping="0.5"/>
                  <inertial pos="-0.0036363636363636364 0.0 -0.12" mass="2.2" fullinertia="0.013853333333333337 0.013984242424242427 0.0016509090909090911 0.0 0.0 0.0"/>
                  <geom type="capsule" size="0.042" fromto="0.0 0.0 -0.03 0.0 0.0 -0.26" name="l_upper_arm_g0" contype="0" conaffinity="1" group="0" rgba="0.62 0.64 0.68 1.0"/>
                  <body name="l_forearm" pos="0.0 0.0 -0.28">
                    <joint name="l_elbow" axis="0.0 1.0 0.0" range="-2.4 0.0" armature="0.060000000000000005" damping="0.5"/>
                    <inertial pos="-0.003214285714285714 0.0 -0.10785714285714286" mass="1.4000000000000001" fullinertia="0.0069296130952380955 0.00698264880952381 0.0007867857142857145 0.0 3.535714285714284e-05 0.0"/>
                    <geom type="capsule" size="0.036" fromto="0.0 0.0 -0.02 0.0 0.0 -0.23" name="l_forearm_g0" contype="0" conaffinity="1" group="0" rgba="0.62 0.64 0.68 1.0"/>
                    <body name="l_wrist_yaw_link" pos="0.0 0.0 -0.25">
                      <joint name="l_wrist_yaw" axis="0.0 0.0 1.0" range="-1.6 1.6" armature="0.02" damping="0.5"/>
                      <inertial pos="0.0 0.0 0.0" mass="0.2" fullinertia="0.00016333333333333336 0.00016333333333333336 0.00016333333333333336 0.0 0.0 0.0"/>
                      <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="l_wrist_yaw_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
                      <body name="l_wrist_pitch_link" pos="0.0 0.0 0.0">
                        <joint name="l_wrist_pitch" axis="0.0 1.0 0.0" range="-1.0 1.0" armature="0.02" damping="0.5"/>
                        <inertial pos="0.0 0.0 0.0" mass="0.2" fullinertia="0.00016333333333333336 0.00016333333333333336 0.00016333333333333336 0.0 0.0 0.0"/>
                        <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="l_wrist_pitch_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
                        <body name="l_hand" pos="0.0 0.0 0.0">
                          <joint name="l_wrist_roll" axis="1.0 0.0 0.0" range="-0.8 0.8" armature="0.02" damping="0.5"/>
                          <inertial pos="0.0 0.0 -0.06" mass="0.4" fullinertia="0.0006933333333333333 0.0005099999999999999 0.00024333333333333333 0.0 0.0 0.0"/>
                          <geom type="box" size="0.015 0.04 0.06" pos="0.0 0.0 -0.07" name="l_hand_g0" contype="0" conaffinity="1" group="0" rgba="0.25 0.27 0.3 1.0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
            <body name="r_shoulder_pitch_link" pos="0.0 -0.19 0.36">
              <joint name="r_shoulder_pitch" axis="0.0 1.0 0.0" range="-3.0 1.0" armature="0.060000000000000005" damping="0.5"/>
              <inertial pos="0.0 0.0 0.0" mass="0.5" fullinertia="0.00040833333333333336 0.00040833333333333336 0.00040833333333333336 0.0 0.0 0.0"/>
              <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="r_shoulder_pitch_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
              <body name="r_shoulder_roll_link" pos="0.0 0.0 0.0">
                <joint name="r_shoulder_roll" axis="1.0 0.0 0.0" range="-2.6 0.2" armature="0.060000000000000005" damping="0.5"/>
                <inertial pos="0.0 0.0 0.0" mass="0.5" fullinertia="0.00040833333333333336 0.00040833333333333336 0.00040833333333333336 0.0 0.0 0.0"/>
                <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="r_shoulder_roll_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
                <body name="r_upper_arm" pos="0.0 0.0 0.0">
                  <joint name="r_shoulder_yaw" axis="0.0 0.0 1.0" range="-1.5 1.5" armature="0.060000000000000005" damping="0.5"/>
                  <inertial pos="-0.0036363636363636364 0.0 -0.12" mass="2.2" fullinertia="0.013853333333333337 0.013984242424242427 0.0016509090909090911 0.0 0.0 0.0"/>
                  <geom type="capsule" size="0.042" fromto="0.0 0.0 -0.03 0.0 0.0 -0.26" name="r_upper_arm_g0" contype="0" conaffinity="1" group="0" rgba="0.62 0.64 0.68 1.0"/>
                  <body name="r_forearm" pos="0.0 0.0 -0.28">
                    <joint name="r_elbow" axis="0.0 1.0 0.0" range="-2.4 0.0" armature="0.060000000000000005" damping="0.5"/>
                    <inertial pos="-0.003214285714285714 0.0 -0.10785714285714286" mass="1.4000000000000001" fullinertia="0.0069296130952380955 0.00698264880952381 0.0007867857142857145 0.0 3.535714285714284e-05 0.0"/>
                    <geom type="capsule" size="0.036" fromto="0.0 0.0 -0.02 0.0 0.0 -0.23" name="r_forearm_g0" contype="0" conaffinity="1" group="0" rgba="0.62 0.64 0.68 1.0"/>
                    <body name="r_wrist_yaw_link" pos="0.0 0.0 -0.25">
                      <joint name="r_wrist_yaw" axis="0.0 0.0 1.0" range="-1.6 1.6" armature="0.02" damping="0.5"/>
                      <inertial pos="0.0 0.0 0.0" mass="0.2" fullinertia="0.00016333333333333336 0.00016333333333333336 0.00016333333333333336 0.0 0.0 0.0"/>
                      <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="r_wrist_yaw_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
                      <body name="r_wrist_pitch_link" pos="0.0 0.0 0.0">
                        <joint name="r_wrist_pitch" axis="0.0 1.0 0.0" range="-1.0 1.0" armature="0.02" damping="0.5"/>
                        <inertial pos="0.0 0.0 0.0" mass="0.2" fullinertia="0.00016333333333333336 0.00016333333333333336 0.00016333333333333336 0.0 0.0 0.0"/>
                        <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="r_wrist_pitch_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
                        <body name="r_hand" pos="0.0 0.0 0.0">
                          <joint name="r_wrist_roll" axis="1.0 0.0 0.0" range="-0.8 0.8" armature="0.02" damping="0.5"/>
                          <inertial pos="0.0 0.0 -0.06" mass="0.4" fullinertia="0.0006933333333333333 0.0005099999999999999 0.00024333333333333333 0.0 0.0 0.0"/>
                          <geom type="box" size="0.015 0.04 0.06" pos="0.0 0.0 -0.07" name="r_hand_g0" contype="0" conaffinity="1" group="0" rgba="0.25 0.27 0.3 1.0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="l_hip_yaw_link" pos="0.0 0.09 -0.05">
        <joint name="l_hip_yaw" axis="0.0 0.0 1.0" range="-0.6 0.8" armature="0.25" damping="0.5"/>
        <inertial pos="0.0 0.0 0.0" mass="0.8" fullinertia="0.0006533333333333335 0.0006533333333333335 0.0006533333333333335 0.0 0.0 0.0"/>
        <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="l_hip_yaw_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
        <body name="l_hip_roll_link" pos="0.0 0.0 0.0">
          <joint name="l_hip_roll" axis="1.0 0.0 0.0" range="-0.4 0.6" armature="0.5" damping="0.5"/>
          <inertial pos="-0.02 0.0 0.0" mass="1.7999999999999998" fullinertia="0.00134 0.0027799999999999995 0.0027799999999999995 0.0 0.0 0.0"/>
          <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="l_hip_roll_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
          <body name="l_thigh" pos="0.0 0.0 0.0">
            <joint name="l_hip_pitch" axis="0.0 1.0 0.0" range="-2.6 0.5" armature="0.5" damping="0.5"/>
            <inertial pos="-0.018750000000000003 0.0 -0.16375" mass="8.0" fullinertia="0.08802916666666666 0.09271666666666667 0.0150375 0.0 -0.0009375000000000008 0.0"/>
            <geom type="capsule" size="0.062" fromto="0.0 0.0 -0.02 0.0 0.0 -0.35" name="l_thigh_g0" contype="0" conaffinity="1" group="0" rgba="0.62 0.64 0.68 1.0"/>
            <body name="l_shank" pos="0.0 0.0 -0.38">
              <joint name="l_knee" axis="0.0 1.0 0.0" range="0.0 2.4" armature="0.5" damping="0.5"/>
              <inertial pos="-0.018181818181818184 0.0 -0.17272727272727273" mass="5.5" fullinertia="0.054611174242424246 0.056792992424242426 0.006344318181818182 0.0 -0.0027272727272727284 0.0"/>
              <geom type="capsule" size="0.05" fromto="0.0 0.0 -0.02 0.0 0.0 -0.34" name="l_shank_g0" contype="0" conaffinity="3" group="0" rgba="0.62 0.64 0.68 1.0"/>
              <body name="l_ankle_pitch_link" pos="0.0 0.0 -0.38">
                <joint name="l_ankle_pitch" axis="0.0 1.0 0.0" range="-0.95 0.75" armature="0.5" damping="0.5"/>
                <inertial pos="0.0 0.0 0.0" mass="0.4" fullinertia="0.00032666666666666673 0.00032666666666666673 0.00032666666666666673 0.0 0.0 0.0"/>
                <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="l_ankle_pitch_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
                <body name="l_foot" pos="0.0 0.0 0.0">
                  <joint name="l_ankle_roll" axis="1.0 0.0 0.0" range="-0.4 0.4" armature="0.5" damping="0.5"/>
                  <inertial pos="0.04 0.0 -0.045" mass="1.2" fullinertia="0.0011600000000000002 0.005919999999999999 0.006759999999999999 0.0 0.0 0.0"/>
                  <geom type="box" size="0.11 0.045000000000000005 0.015" pos="0.04999999999999999 0.0 -0.045" name="l_foot_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
                  <body name="l_sole" pos="0.04999999999999999 0.0 -0.07">
                    <inertial pos="0.0 0.0 0.005" mass="0.02" fullinertia="1.6833333333333337e-05 9.616666666666667e-05 0.00011266666666666666 0.0 0.0 0.0"/>
                    <geom type="box" size="0.12 0.05 0.005" pos="0.0 0.0 0.005" name="l_sole_g0" contype="0" conaffinity="1" group="0" rgba="0.93 0.55 0.14 1.0"/>
                    <site name="l_sole_ft" pos="0.0 0.0 0.0" size="0.01"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="r_hip_yaw_link" pos="0.0 -0.09 -0.05">
        <joint name="r_hip_yaw" axis="0.0 0.0 1.0" range="-0.8 0.6" armature="0.25" damping="0.5"/>
        <inertial pos="0.0 0.0 0.0" mass="0.8" fullinertia="0.0006533333333333335 0.0006533333333333335 0.0006533333333333335 0.0 0.0 0.0"/>
        <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="r_hip_yaw_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
        <body name="r_hip_roll_link" pos="0.0 0.0 0.0">
          <joint name="r_hip_roll" axis="1.0 0.0 0.0" range="-0.6 0.4" armature="0.5" damping="0.5"/>
          <inertial pos="-0.02 0.0 0.0" mass="1.7999999999999998" fullinertia="0.00134 0.0027799999999999995 0.0027799999999999995 0.0 0.0 0.0"/>
          <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="r_hip_roll_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
          <body name="r_thigh" pos="0.0 0.0 0.0">
            <joint name="r_hip_pitch" axis="0.0 1.0 0.0" range="-2.6 0.5" armature="0.5" damping="0.5"/>
            <inertial pos="-0.018750000000000003 0.0 -0.16375" mass="8.0" fullinertia="0.08802916666666666 0.09271666666666667 0.0150375 0.0 -0.0009375000000000008 0.0"/>
            <geom type="capsule" size="0.062" fromto="0.0 0.0 -0.02 0.0 0.0 -0.35" name="r_thigh_g0" contype="0" conaffinity="1" group="0" rgba="0.62 0.64 0.68 1.0"/>
            <body name="r_shank" pos="0.0 0.0 -0.38">
              <joint name="r_knee" axis="0.0 1.0 0.0" range="0.0 2.4" armature="0.5" damping="0.5"/>
              <inertial pos="-0.018181818181818184 0.0 -0.17272727272727273" mass="5.5" fullinertia="0.054611174242424246 0.056792992424242426 0.006344318181818182 0.0 -0.0027272727272727284 0.0"/>
              <geom type="capsule" size="0.05" fromto="0.0 0.0 -0.02 0.0 0.0 -0.34" name="r_shank_g0" contype="0" conaffinity="3" group="0" rgba="0.62 0.64 0.68 1.0"/>
              <body name="r_ankle_pitch_link" pos="0.0 0.0 -0.38">
                <joint name="r_ankle_pitch" axis="0.0 1.0 0.0" range="-0.95 0.75" armature="0.5" damping="0.5"/>
                <inertial pos="0.0 0.0 0.0" mass="0.4" fullinertia="0.00032666666666666673 0.00032666666666666673 0.00032666666666666673 0.0 0.0 0.0"/>
                <geom type="sphere" size="0.045" pos="0.0 0.0 0.0" name="r_ankle_pitch_link_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
                <body name="r_foot" pos="0.0 0.0 0.0">
                  <joint name="r_ankle_roll" axis="1.0 0.0 0.0" range="-0.4 0.4" armature="0.5" damping="0.5"/>
                  <inertial pos="0.04 0.0 -0.045" mass="1.2" fullinertia="0.0011600000000000002 0.005919999999999999 0.006759999999999999 0.0 0.0 0.0"/>
                  <geom type="box" size="0.11 0.045000000000000005 0.015" pos="0.04999999999999999 0.0 -0.045" name="r_foot_g0" contype="0" conaffinity="0" group="1" rgba="0.25 0.27 0.3 1.0"/>
                  <body name="r_sole" pos="0.04999999999999999 0.0 -0.07">
                    <inertial pos="0.0 0.0 0.005" mass="0.02" fullinertia="1.6833333333333337e-05 9.616666666666667e-05 0.00011266666666666666 0.0 0.0 0.0"/>
                    <geom type="box" size="0.12 0.05 0.005" pos="0.0 0.0 0.005" name="r_sole_g0" contype="0" conaffinity="1" group="0" rgba="0.93 0.55 0.14 1.0"/>
                    <site name="r_sole_ft" pos="0.0 0.0 0.0" size="0.01"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="waist_yaw" joint="waist_yaw" kp="3000.0" kv="240.0" forcerange="-120.0 120.0" ctrlrange="-1.8 1.8"/>
    <position name="waist_roll" joint="waist_roll" kp="3000.0" kv="240.0" forcerange="-200.0 200.0" ctrlrange="-1.5 1.5"/>
    <position name="waist_pitch" joint="waist_pitch" kp="3000.0" kv="240.0" forcerange="-250.0 250.0" ctrlrange="-1.5 2.3"/>
    <position name="neck_yaw" joint="neck_yaw" kp="150.0" kv="12.0" forcerange="-20.0 20.0" ctrlrange="-2.2 2.2"/>
    <position name="neck_pitch" joint="neck_pitch" kp="150.0" kv="12.0" forcerange="-20.0 20.0" ctrlrange="-1.6 1.8"/>
    <position name="l_shoulder_pitch" joint="l_shoulder_pitch" kp="300.0" kv="24.0" forcerange="-60.0 60.0" ctrlrange="-4.0 2.0"/>
    <position name="l_shoulder_roll" joint="l_shoulder_roll" kp="300.0" kv="24.0" forcerange="-60.0 60.0" ctrlrange="-1.2 3.6"/>
    <position name="l_shoulder_yaw" joint="l_shoulder_yaw" kp="300.0" kv="24.0" forcerange="-40.0 40.0" ctrlrange="-2.5 2.5"/>
    <position name="l_elbow" joint="l_elbow" kp="300.0" kv="24.0" forcerange="-40.0 40.0" ctrlrange="-3.4 1.0"/>
    <position name="l_wrist_yaw" joint="l_wrist_yaw" kp="150.0" kv="12.0" forcerange="-15.0 15.0" ctrlrange="-2.6 2.6"/>
    <position name="l_wrist_pitch" joint="l_wrist_pitch" kp="150.0" kv="12.0" forcerange="-15.0 15.0" ctrlrange="-2.0 2.0"/>
    <position name="l_wrist_roll" joint="l_wrist_roll" kp="150.0" kv="12.0" forcerange="-15.0 15.0" ctrlrange="-1.8 1.8"/>
    <position name="r_shoulder_pitch" joint="r_shoulder_pitch" kp="300.0" kv="24.0" forcerange="-60.0 60.0" ctrlrange="-4.0 2.0"/>
    <position name="r_shoulder_roll" joint="r_shoulder_roll" kp="300.0" kv="24.0" forcerange="-60.0 60.0" ctrlrange="-3.6 1.2"/>
    <position name="r_shoulder_yaw" joint="r_shoulder_yaw" kp="300.0" kv="24.0" forcerange="-40.0 40.0" ctrlrange="-2.5 2.5"/>
    <position name="r_elbow" joint="r_elbow" kp="300.0" kv="24.0" forcerange="-40.0 40.0" ctrlrange="-3.4 1.0"/>
    <position name="r_wrist_yaw" joint="r_wrist_yaw" kp="150.0" kv="12.0" forcerange="-15.0 15.0" ctrlrange="-2.6 2.6"/>
    <position name="r_wrist_pitch" joint="r_wrist_pitch" kp="150.0" kv="12.0" forcerange="-15.0 15.0" ctrlrange="-2.0 2.0"/>
    <position name="r_wrist_roll" joint="r_wrist_roll" kp="150.0" kv="12.0" forcerange="-15.0 15.0" ctrlrange="-1.8 1.8"/>
    <position name="l_hip_yaw" joint="l_hip_yaw" kp="1500.0" kv="120.0" forcerange="-80.0 80.0" ctrlrange="-1.6 1.8"/>
    <position name="l_hip_roll" joint="l_hip_roll" kp="3000.0" kv="240.0" forcerange="-180.0 180.0" ctrlrange="-1.4 1.6"/>
    <position name="l_hip_pitch" joint="l_hip_pitch" kp="3000.0" kv="240.0" forcerange="-250.0 250.0" ctrlrange="-3.6 1.5"/>
    <position name="l_knee" joint="l_knee" kp="3000.0" kv="240.0" forcerange="-250.0 250.0" ctrlrange="-1.0 3.4"/>
    <position name="l_ankle_pitch" joint="l_ankle_pitch" kp="3000.0" kv="240.0" forcerange="-160.0 160.0" ctrlrange="-1.95 1.75"/>
    <position name="l_ankle_roll" joint="l_ankle_roll" kp="3000.0" kv="240.0" forcerange="-120.0 120.0" ctrlrange="-1.4 1.4"/>
    <position name="r_hip_yaw" joint="r_hip_yaw" kp="1500.0" kv="120.0" forcerange="-80.0 80.0" ctrlrange="-1.8 1.6"/>
    <position name="r_hip_roll" joint="r_hip_roll" kp="3000.0" kv="240.0" forcerange="-180.0 180.0" ctrlrange="-1.6 1.4"/>
    <position name="r_hip_pitch" joint="r_hip_pitch" kp="3000.0" kv="240.0" forcerange="-250.0 250.0" ctrlrange="-3.6 1.5"/>
    <position name="r_knee" joint="r_knee" kp="3000.0" kv="240.0" forcerange="-250.0 250.0" ctrlrange="-1.0 3.4"/>
    <position name="r_ankle_pitch" joint="r_ankle_pitch" kp="3000.0" kv="240.0" forcerange="-160.0 160.0" ctrlrange="-1.95 1.75"/>
    <position name="r_ankle_roll" joint="r_ankle_roll" kp="3000.0" kv="240.0" forcerange="-120.0 120.0" ctrlrange="-1.4 1.4"/>
  </actuator>
  <sensor>
    <force name="l_sole_ft_force" site="l_sole_ft"/>
    <torque name="l_sole_ft_torque" site="l_sole_ft"/>
    <force name="r_sole_ft_force" site="r_sole_ft"/>
    <torque name="r_sole_ft_torque" site="r_sole_ft"/>
    <subtreecom name="com" body="pelvis"/>
  </sensor>
</mujoco>
