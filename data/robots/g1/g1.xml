<mujoco model="g1_29dof_rev_1_0">
  <compiler angle="radian"/>

  <option integrator="implicitfast"/>

  <size nkey="1"/>

  <default>
    <default class="collision">
      <geom contype="2" conaffinity="3" group="3" rgba="0.2 0.6 0.2 0.3" density="0"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" rgba="0.75 0.75 0.77 1" density="0"/>
      <default class="motor">
        <geom rgba="0.2 0.2 0.22 1"/>
      </default>
    </default>
    <default class="site">
      <site size="0.01 0.01 0.01" group="4" rgba="1 0.2 0.2 1"/>
    </default>
  </default>

  <worldbody>
    <body name="pelvis" pos="0 0 0.793">
      <inertial pos="0 0 -0.07605" quat="1 0 -0.000399148 0" mass="3.813" diaginertia="0.010549 0.0093089 0.0079184"/>
      <joint name="floating_base_joint" type="free"/>
      <geom name="pelvis_collision" class="collision" size="0.056 0.066 0.077" pos="0.001 0 -0.075" type="box"/>
      <geom class="visual" size="0.056 0.066 0.077" pos="0.001 0 -0.075" type="box"/>
      <site name="pelvis_imu" class="site" pos="0.04525 0 -0.08339"/>
      <body name="left_hip_pitch_link" pos="0 0.064452 -0.1027">
        <inertial pos="0.002741 0.047791 -0.02606" quat="0.954862 0.293964 0.0302556 0.030122" mass="1.35" diaginertia="0.00181517 0.00153422 0.00116212"/>
        <joint name="left_hip_pitch_joint" range="-2.5307 2.8798" armature="0.0101775" axis="0 1 0" limited="true"/>
        <geom class="motor" size="0.045 0.035" pos="0 0.04 0" quat="0.707107 -0.707107 0 0" type="cylinder"/>
        <body name="left_hip_roll_link" pos="0 0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial pos="0.029812 -0.001045 -0.087934" quat="0.977808 -1.97119e-05 0.205576 -0.0403793" mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755"/>
          <joint name="left_hip_roll_joint" range="-0.5236 2.9671" armature="0.0251019" axis="1 0 0" limited="true"/>
          <geom name="left_hip_collision" class="collision" size="0.05 0.0425" pos="0.025 0 -0.0425" type="capsule"/>
          <geom class="visual" size="0.05 0.0425" pos="0.025 0 -0.0425" type="capsule"/>
          <body name="left_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 -0.010981 -0.15078" quat="0.600598 0.15832 0.223482 0.751181" mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139"/>
            <joint name="left_hip_yaw_joint" range="-2.7576 2.7576" armature="0.0101775" limited="true"/>
            <geom name="left_thigh_collision" class="collision" size="0.055 0.0738241" pos="-0.035 0 -0.105" quat="0.969657 0 0.244468 0" type="capsule"/>
            <geom class="visual" size="0.055 0.0738241" pos="-0.035 0 -0.105" quat="0.969657 0 0.244468 0" type="capsule"/>
            <body name="left_knee_link" pos="-0.078273 0.0021489 -0.17734" quat="0.996179 0 0.0873386 0">
              <inertial pos="0.005457 0.003964 -0.12074" quat="0.923418 -0.0327699 0.0158246 0.382067" mass="1.932" diaginertia="0.0113804 0.0112778 0.00146458"/>
              <joint name="left_knee_joint" range="-0.087267 2.8798" armature="0.0251019" axis="0 1 0" limited="true"/>
              <geom name="left_shin_collision" class="collision" size="0.045 0.132546" pos="0.0095 0 -0.1375" quat="0.999913 0 0.0132041 0" type="capsule"/>
              <geom class="visual" size="0.045 0.132546" pos="0.0095 0 -0.1375" quat="0.999913 0 0.0132041 0" type="capsule"/>
              <body name="left_ankle_pitch_link" pos="0 -9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053" mass="0.074" diaginertia="1.89e-05 1.40805e-05 6.9195e-06"/>
                <joint name="left_ankle_pitch_joint" range="-0.87267 0.5236" armature="0.00721945" axis="0 1 0" limited="true"/>
                <geom class="motor" size="0.02 0.025" quat="0.707107 -0.707107 0 0" type="cylinder"/>
                <body name="left_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425" quat="-0.000481092 0.728482 -0.000618967 0.685065" mass="0.608" diaginertia="0.00167218 0.0016161 0.000217621"/>
                  <joint name="left_ankle_roll_joint" range="-0.2618 0.2618" armature="0.00721945" axis="1 0 0" limited="true"/>
                  <geom name="left_foot_collision" class="collision" size="0.098 0.034 0.017" pos="0.038 0 -0.008" type="box"/>
                  <geom class="visual" size="0.098 0.034 0.017" pos="0.038 0 -0.008" type="box"/>
                  <geom name="left_sole0_collision" class="collision" size="0.01" pos="0.128 0.018 -0.025"/>
                  <geom class="visual" size="0.01" pos="0.128 0.018 -0.025"/>
                  <geom name="left_sole1_collision" class="collision" size="0.01" pos="0.128 -0.018 -0.025"/>
                  <geom class="visual" size="0.01" pos="0.128 -0.018 -0.025"/>
                  <geom name="left_sole2_collision" class="collision" size="0.01" pos="0.075 0.027 -0.025"/>
                  <geom class="visual" size="0.01" pos="0.075 0.027 -0.025"/>
                  <geom name="left_sole3_collision" class="collision" size="0.01" pos="0.075 -0.027 -0.025"/>
                  <geom class="visual" size="0.01" pos="0.075 -0.027 -0.025"/>
                  <geom name="left_sole4_collision" class="collision" size="0.01" pos="0 0.021 -0.025"/>
                  <geom class="visual" size="0.01" pos="0 0.021 -0.025"/>
                  <geom name="left_sole5_collision" class="collision" size="0.01" pos="0 -0.021 -0.025"/>
                  <geom class="visual" size="0.01" pos="0 -0.021 -0.025"/>
                  <geom name="left_sole6_collision" class="collision" size="0.01" pos="-0.054 0.018 -0.025"/>
                  <geom class="visual" size="0.01" pos="-0.054 0.018 -0.025"/>
                  <geom name="left_sole7_collision" class="collision" size="0.01" pos="-0.054 -0.018 -0.025"/>
                  <geom class="visual" size="0.01" pos="-0.054 -0.018 -0.025"/>
                  <site name="left_sole" class="site" pos="0.038 0 -0.035"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip_pitch_link" pos="0 -0.064452 -0.1027">
        <inertial pos="0.002741 -0.047791 -0.02606" quat="0.954862 -0.293964 0.0302556 -0.030122" mass="1.35" diaginertia="0.00181517 0.00153422 0.00116212"/>
        <joint name="right_hip_pitch_joint" range="-2.5307 2.8798" armature="0.0101775" axis="0 1 0" limited="true"/>
        <geom class="motor" size="0.045 0.035" pos="0 -0.04 0" quat="0.707107 -0.707107 0 0" type="cylinder"/>
        <body name="right_hip_roll_link" pos="0 -0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial pos="0.029812 0.001045 -0.087934" quat="0.977808 1.97119e-05 0.205576 0.0403793" mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755"/>
          <joint name="right_hip_roll_joint" range="-2.9671 0.5236" armature="0.0251019" axis="1 0 0" limited="true"/>
          <geom name="right_hip_collision" class="collision" size="0.05 0.0425" pos="0.025 0 -0.0425" type="capsule"/>
          <geom class="visual" size="0.05 0.0425" pos="0.025 0 -0.0425" type="capsule"/>
          <body name="right_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 0.010981 -0.15078" quat="0.751181 0.223482 0.15832 0.600598" mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139"/>
            <joint name="right_hip_yaw_joint" range="-2.7576 2.7576" armature="0.0101775" limited="true"/>
            <geom name="right_thigh_collision" class="collision" size="0.055 0.0738241" pos="-0.035 0 -0.105" quat="0.969657 0 0.244468 0" type="capsule"/>
            <geom class="visual" size="0.055 0.0738241" pos="-0.035 0 -0.105" quat="0.969657 0 0.244468 0" type="capsule"/>
            <body name="right_knee_link" pos="-0.078273 -0.0021489 -0.17734" quat="0.996179 0 0.0873386 0">
              <inertial pos="0.005457 -0.003964 -0.12074" quat="0.923439 0.0345276 0.0116333 -0.382012" mass="1.932" diaginertia="0.011374 0.0112843 0.00146452"/>
              <joint name="right_knee_joint" range="-0.087267 2.8798" armature="0.0251019" axis="0 1 0" limited="true"/>
              <geom name="right_shin_collision" class="collision" size="0.045 0.132546" pos="0.0095 0 -0.1375" quat="0.999913 0 0.0132041 0" type="capsule"/>
              <geom class="visual" size="0.045 0.132546" pos="0.0095 0 -0.1375" quat="0.999913 0 0.0132041 0" type="capsule"/>
              <body name="right_ankle_pitch_link" pos="0 9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053" mass="0.074" diaginertia="1.89e-05 1.40805e-05 6.9195e-06"/>
                <joint name="right_ankle_pitch_joint" range="-0.87267 0.5236" armature="0.00721945" axis="0 1 0" limited="true"/>
                <geom class="motor" size="0.02 0.025" quat="0.707107 -0.707107 0 0" type="cylinder"/>
                <body name="right_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425" quat="0.000481092 0.728482 0.000618967 0.685065" mass="0.608" diaginertia="0.00167218 0.0016161 0.000217621"/>
                  <joint name="right_ankle_roll_joint" range="-0.2618 0.2618" armature="0.00721945" axis="1 0 0" limited="true"/>
                  <geom name="right_foot_collision" class="collision" size="0.098 0.034 0.017" pos="0.038 0 -0.008" type="box"/>
                  <geom class="visual" size="0.098 0.034 0.017" pos="0.038 0 -0.008" type="box"/>
                  <geom name="right_sole0_collision" class="collision" size="0.01" pos="0.128 -0.018 -0.025"/>
                  <geom class="visual" size="0.01" pos="0.128 -0.018 -0.025"/>
                  <geom name="right_sole1_collision" class="collision" size="0.01" pos="0.128 0.018 -0.025"/>
                  <geom class="visual" size="0.01" pos="0.128 0.018 -0.025"/>
                  <geom name="right_sole2_collision" class="collision" size="0.01" pos="0.075 -0.027 -0.025"/>
                  <geom class="visual" size="0.01" pos="0.075 -0.027 -0.025"/>
                  <geom name="right_sole3_collision" class="collision" size="0.01" pos="0.075 0.027 -0.025"/>
                  <geom class="visual" size="0.01" pos="0.075 0.027 -0.025"/>
                  <geom name="right_sole4_collision" class="collision" size="0.01" pos="0 -0.021 -0.025"/>
                  <geom class="visual" size="0.01" pos="0 -0.021 -0.025"/>
                  <geom name="right_sole5_collision" class="collision" size="0.01" pos="0 0.021 -0.025"/>
                  <geom class="visual" size="0.01" pos="0 0.021 -0.025"/>
                  <geom name="right_sole6_collision" class="collision" size="0.01" pos="-0.054 -0.018 -0.025"/>
                  <geom class="visual" size="0.01" pos="-0.054 -0.018 -0.025"/>
                  <geom name="right_sole7_collision" class="collision" size="0.01" pos="-0.054 0.018 -0.025"/>
                  <geom class="visual" size="0.01" pos="-0.054 0.018 -0.025"/>
                  <site name="right_sole" class="site" pos="0.038 0 -0.035"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="waist_yaw_link">
        <inertial pos="0.003494 0.000233 0.018034" quat="0.289697 0.591001 -0.337795 0.672821" mass="0.214" diaginertia="0.000163531 0.000107714 0.000102205"/>
        <joint name="waist_yaw_joint" range="-2.618 2.618" armature="0.0101775" limited="true"/>
        <geom class="motor" size="0.045 0.025" pos="0 0 0.025" type="cylinder"/>
        <body name="waist_roll_link" pos="-0.0039635 0 0.044">
          <inertial pos="0 2.3e-05 0" quat="0.5 0.5 -0.5 0.5" mass="0.086" diaginertia="8.245e-06 7.079e-06 6.339e-06"/>
          <joint name="waist_roll_joint" range="-0.52 0.52" armature="0.00721945" axis="1 0 0" limited="true"/>
          <geom class="motor" size="0.02 0.02" quat="0.707107 0 0.707107 0" type="cylinder"/>
          <body name="torso_link">
            <inertial pos="0.00203158 0.000339683 0.184568" quat="0.999803 -6.03319e-05 0.0198256 0.00131986" mass="7.818" diaginertia="0.121847 0.109825 0.0273735"/>
            <joint name="waist_pitch_joint" range="-0.52 0.52" armature="0.00721945" axis="0 1 0" limited="true"/>
            <geom name="torso_collision" class="collision" size="0.072 0.1 0.155" pos="0.009 0 0.15" type="box"/>
            <geom class="visual" size="0.072 0.1 0.155" pos="0.009 0 0.15" type="box"/>
            <geom name="head_collision" class="collision" size="0.068 0.025" pos="0.01 0 0.395" quat="0 1 0 0" type="capsule"/>
            <geom class="visual" size="0.068 0.025" pos="0.01 0 0.395" quat="0 1 0 0" type="capsule"/>
            <site name="torso_imu" class="site" pos="-0.03959 -0.00224 0.14792"/>
            <site name="head" class="site" pos="0.008 0 0.44"/>
            <body name="left_shoulder_pitch_link" pos="0.0039563 0.10022 0.24778" quat="0.990264 0.139201 1.38722e-05 -9.86868e-05">
              <inertial pos="0 0.035892 -0.011628" quat="0.654152 0.0130458 -0.326267 0.68225" mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="left_shoulder_pitch_joint" range="-3.0892 2.6704" armature="0.00360972" axis="0 1 0" limited="true"/>
              <geom class="motor" size="0.035 0.03" pos="0 0.04 0" quat="0.707107 -0.707107 0 0" type="cylinder"/>
              <body name="left_shoulder_roll_link" pos="0 0.038 -0.013831" quat="0.990268 -0.139172 0 0">
                <inertial pos="-0.000227 0.00727 -0.063243" quat="0.701256 -0.0196223 -0.00710317 0.712604" mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="left_shoulder_roll_joint" range="-1.5882 2.2515" armature="0.00360972" axis="1 0 0" limited="true"/>
                <geom name="left_shoulder_collision" class="collision" size="0.042 0.03" pos="0 0.003 -0.03" type="capsule"/>
                <geom class="visual" size="0.042 0.03" pos="0 0.003 -0.03" type="capsule"/>
                <body name="left_shoulder_yaw_link" pos="0 0.00624 -0.1032">
                  <inertial pos="0.010773 -0.002949 -0.072009" quat="0.716879 -0.0964829 -0.0679942 0.687134" mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="left_shoulder_yaw_joint" range="-2.618 2.618" armature="0.00360972" limited="true"/>
                  <geom name="left_upper_arm_collision" class="collision" size="0.04 0.04005" pos="0.01 0 -0.04" quat="0.999688 0 -0.0249766 0" type="capsule"/>
                  <geom class="visual" size="0.04 0.04005" pos="0.01 0 -0.04" quat="0.999688 0 -0.0249766 0" type="capsule"/>
                  <body name="left_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 0.004454 -0.010062" quat="0.541765 0.636132 0.388821 0.388129" mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="left_elbow_joint" range="-1.0472 2.0944" armature="0.00360972" axis="0 1 0" limited="true"/>
                    <geom name="left_forearm_collision" class="collision" size="0.035 0.0450694" pos="0.045 0 -0.0075" quat="0.726454 0 -0.687215 0" type="capsule"/>
                    <geom class="visual" size="0.035 0.0450694" pos="0.045 0 -0.0075" quat="0.726454 0 -0.687215 0" type="capsule"/>
                    <body name="left_wrist_roll_link" pos="0.1 0.00188791 -0.01">
                      <inertial pos="0.0171394 0.000537591 4.8864e-07" quat="0.575338 0.411667 -0.574906 0.411094" mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="left_wrist_roll_joint" range="-1.97222 1.97222" armature="0.00360972" axis="1 0 0" limited="true"/>
                      <geom class="motor" size="0.03 0.025" pos="0.025 0 0" quat="0.707107 0 0.707107 0" type="cylinder"/>
                      <body name="left_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 -0.00111685 -0.00111658" quat="0.249998 0.661363 0.293036 0.643608" mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="left_wrist_pitch_joint" range="-1.61443 1.61443" armature="0.00425" axis="0 1 0" limited="true"/>
                        <geom name="left_wrist_collision" class="collision" size="0.032 0.045" pos="0.015 0 0" quat="0.707107 0 -0.707107 0" type="capsule"/>
                        <geom class="visual" size="0.032 0.045" pos="0.015 0 0" quat="0.707107 0 -0.707107 0" type="capsule"/>
                        <body name="left_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 0.000191745 0.00161742" quat="0.510571 0.526295 0.468078 0.493188" mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="left_wrist_yaw_joint" range="-1.61443 1.61443" armature="0.00425" limited="true"/>
                          <geom name="left_hand_collision" class="collision" size="0.046 0.0275" pos="0.1075 -0.008 0.008" quat="0.707107 0 -0.707107 0" type="capsule"/>
                          <geom class="visual" size="0.046 0.0275" pos="0.1075 -0.008 0.008" quat="0.707107 0 -0.707107 0" type="capsule"/>
                          <site name="left_fist" class="site" pos="0.106 -0.004 0.003"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
            <body name="right_shoulder_pitch_link" pos="0.0039563 -0.10021 0.24778" quat="0.990264 -0.139201 1.38722e-05 9.86868e-05">
              <inertial pos="0 -0.035892 -0.011628" quat="0.68225 -0.326267 0.0130458 0.654152" mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="right_shoulder_pitch_joint" range="-3.0892 2.6704" armature="0.00360972" axis="0 1 0" limited="true"/>
              <geom class="motor" size="0.035 0.03" pos="0 -0.04 0" quat="0.707107 -0.707107 0 0" type="cylinder"/>
              <body name="right_shoulder_roll_link" pos="0 -0.038 -0.013831" quat="0.990268 0.139172 0 0">
                <inertial pos="-0.000227 -0.00727 -0.063243" quat="0.712604 -0.00710317 -0.0196223 0.701256" mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="right_shoulder_roll_joint" range="-2.2515 1.5882" armature="0.00360972" axis="1 0 0" limited="true"/>
                <geom name="right_shoulder_collision" class="collision" size="0.042 0.03" pos="0 -0.003 -0.03" type="capsule"/>
                <geom class="visual" size="0.042 0.03" pos="0 -0.003 -0.03" type="capsule"/>
                <body name="right_shoulder_yaw_link" pos="0 -0.00624 -0.1032">
                  <inertial pos="0.010773 0.002949 -0.072009" quat="0.687134 -0.0679942 -0.0964829 0.716879" mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="right_shoulder_yaw_joint" range="-2.618 2.618" armature="0.00360972" limited="true"/>
                  <geom name="right_upper_arm_collision" class="collision" size="0.04 0.04005" pos="0.01 0 -0.04" quat="0.999688 0 -0.0249766 0" type="capsule"/>
                  <geom class="visual" size="0.04 0.04005" pos="0.01 0 -0.04" quat="0.999688 0 -0.0249766 0" type="capsule"/>
                  <body name="right_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 -0.004454 -0.010062" quat="0.388129 0.388821 0.636132 0.541765" mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="right_elbow_joint" range="-1.0472 2.0944" armature="0.00360972" axis="0 1 0" limited="true"/>
                    <geom name="right_forearm_collision" class="collision" size="0.035 0.0450694" pos="0.045 0 -0.0075" quat="0.726454 0 -0.687215 0" type="capsule"/>
                    <geom class="visual" size="0.035 0.0450694" pos="0.045 0 -0.0075" quat="0.726454 0 -0.687215 0" type="capsule"/>
                    <body name="right_wrist_roll_link" pos="0.1 -0.00188791 -0.01">
                      <inertial pos="0.0171394 -0.000537591 4.8864e-07" quat="0.411667 0.575338 -0.411094 0.574906" mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="right_wrist_roll_joint" range="-1.97222 1.97222" armature="0.00360972" axis="1 0 0" limited="true"/>
                      <geom class="motor" size="0.03 0.025" pos="0.025 0 0" quat="0.707107 0 0.707107 0" type="cylinder"/>
                      <body name="right_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 0.00111685 -0.00111658" quat="0.643608 0.293036 0.661363 0.249998" mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="right_wrist_pitch_joint" range="-1.61443 1.61443" armature="0.00425" axis="0 1 0" limited="true"/>
                        <geom name="right_wrist_collision" class="collision" size="0.032 0.045" pos="0.015 0 0" quat="0.707107 0 -0.707107 0" type="capsule"/>
                        <geom class="visual" size="0.032 0.045" pos="0.015 0 0" quat="0.707107 0 -0.707107 0" type="capsule"/>
                        <body name="right_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 -0.000191745 0.00161742" quat="0.493188 0.468078 0.526295 0.510571" mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="right_wrist_yaw_joint" range="-1.61443 1.61443" armature="0.00425" limited="true"/>
                          <geom name="right_hand_collision" class="collision" size="0.046 0.0275" pos="0.1075 0.008 0.008" quat="0.707107 0 -0.707107 0" type="capsule"/>
                          <geom class="visual" size="0.046 0.0275" pos="0.1075 0.008 0.008" quat="0.707107 0 -0.707107 0" type="capsule"/>
                          <site name="right_fist" class="site" pos="0.106 0.004 0.003"/>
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
    </body>
  </worldbody>

  <contact>
    <exclude body1="pelvis" body2="left_hip_roll_link"/>
    <exclude body1="left_hip_roll_link" body2="left_hip_yaw_link"/>
    <exclude body1="left_hip_yaw_link" body2="left_knee_link"/>
    <exclude body1="left_knee_link" body2="left_ankle_roll_link"/>
    <exclude body1="pelvis" body2="right_hip_roll_link"/>
    <exclude body1="right_hip_roll_link" body2="right_hip_yaw_link"/>
    <exclude body1="right_hip_yaw_link" body2="right_knee_link"/>
    <exclude body1="right_knee_link" body2="right_ankle_roll_link"/>
    <exclude body1="pelvis" body2="torso_link"/>
    <exclude body1="torso_link" body2="left_shoulder_roll_link"/>
    <exclude body1="left_shoulder_roll_link" body2="left_shoulder_yaw_link"/>
    <exclude body1="left_shoulder_yaw_link" body2="left_elbow_link"/>
    <exclude body1="left_elbow_link" body2="left_wrist_pitch_link"/>
    <exclude body1="left_wrist_pitch_link" body2="left_wrist_yaw_link"/>
    <exclude body1="torso_link" body2="right_shoulder_roll_link"/>
    <exclude body1="right_shoulder_roll_link" body2="right_shoulder_yaw_link"/>
    <exclude body1="right_shoulder_yaw_link" body2="right_elbow_link"/>
    <exclude body1="right_elbow_link" body2="right_wrist_pitch_link"/>
    <exclude body1="right_wrist_pitch_link" body2="right_wrist_yaw_link"/>
  </contact>

  <actuator>
    <general name="left_hip_pitch_joint" joint="left_hip_pitch_joint" ctrllimited="false" forcelimited="true" forcerange="-88 88" input="pos" biastype="affine" gainprm="40.1792" biasprm="0 -40.1792 -2.55789"/>
    <general name="left_hip_roll_joint" joint="left_hip_roll_joint" ctrllimited="false" forcelimited="true" forcerange="-139 139" input="pos" biastype="affine" gainprm="99.0984" biasprm="0 -99.0984 -6.3088"/>
    <general name="left_hip_yaw_joint" joint="left_hip_yaw_joint" ctrllimited="false" forcelimited="true" forcerange="-88 88" input="pos" biastype="affine" gainprm="40.1792" biasprm="0 -40.1792 -2.55789"/>
    <general name="left_knee_joint" joint="left_knee_joint" ctrllimited="false" forcelimited="true" forcerange="-139 139" input="pos" biastype="affine" gainprm="99.0984" biasprm="0 -99.0984 -6.3088"/>
    <general name="left_ankle_pitch_joint" joint="left_ankle_pitch_joint" ctrllimited="false" forcelimited="true" forcerange="-50 50" input="pos" biastype="affine" gainprm="28.5012" biasprm="0 -28.5012 -1.81445"/>
    <general name="left_ankle_roll_joint" joint="left_ankle_roll_joint" ctrllimited="false" forcelimited="true" forcerange="-50 50" input="pos" biastype="affine" gainprm="28.5012" biasprm="0 -28.5012 -1.81445"/>
    <general name="right_hip_pitch_joint" joint="right_hip_pitch_joint" ctrllimited="false" forcelimited="true" forcerange="-88 88" input="pos" biastype="affine" gainprm="40.1792" biasprm="0 -40.1792 -2.55789"/>
    <general name="right_hip_roll_joint" joint="right_hip_roll_joint" ctrllimited="false" forcelimited="true" forcerange="-139 139" input="pos" biastype="affine" gainprm="99.0984" biasprm="0 -99.0984 -6.3088"/>
    <general name="right_hip_yaw_joint" joint="right_hip_yaw_joint" ctrllimited="false" forcelimited="true" forcerange="-88 88" input="pos" biastype="affine" gainprm="40.1792" biasprm="0 -40.1792 -2.55789"/>
    <general name="right_knee_joint" joint="right_knee_joint" ctrllimited="false" forcelimited="true" forcerange="-139 139" input="pos" biastype="affine" gainprm="99.0984" biasprm="0 -99.0984 -6.3088"/>
    <general name="right_ankle_pitch_joint" joint="right_ankle_pitch_joint" ctrllimited="false" forcelimited="true" forcerange="-50 50" input="pos" biastype="affine" gainprm="28.5012" biasprm="0 -28.5012 -1.81445"/>
    <general name="right_ankle_roll_joint" joint="right_ankle_roll_joint" ctrllimited="false" forcelimited="true" forcerange="-50 50" input="pos" biastype="affine" gainprm="28.5012" biasprm="0 -28.5012 -1.81445"/>
    <general name="waist_yaw_joint" joint="waist_yaw_joint" ctrllimited="false" forcelimited="true" forcerange="-88 88" input="pos" biastype="affine" gainprm="40.1792" biasprm="0 -40.1792 -2.55789"/>
    <general name="waist_roll_joint" joint="waist_roll_joint" ctrllimited="false" forcelimited="true" forcerange="-50 50" input="pos" biastype="affine" gainprm="28.5012" biasprm="0 -28.5012 -1.81445"/>
    <general name="waist_pitch_joint" joint="waist_pitch_joint" ctrllimited="false" forcelimited="true" forcerange="-50 50" input="pos" biastype="affine" gainprm="28.5012" biasprm="0 -28.5012 -1.81445"/>
    <general name="left_shoulder_pitch_joint" joint="left_shoulder_pitch_joint" ctrllimited="false" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="14.2506" biasprm="0 -14.2506 -0.907223"/>
    <general name="left_shoulder_roll_joint" joint="left_shoulder_roll_joint" ctrllimited="false" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="14.2506" biasprm="0 -14.2506 -0.907223"/>
    <general name="left_shoulder_yaw_joint" joint="left_shoulder_yaw_joint" ctrllimited="false" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="14.2506" biasprm="0 -14.2506 -0.907223"/>
    <general name="left_elbow_joint" joint="left_elbow_joint" ctrllimited="false" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="14.2506" biasprm="0 -14.2506 -0.907223"/>
    <general name="left_wrist_roll_joint" joint="left_wrist_roll_joint" ctrllimited="false" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="14.2506" biasprm="0 -14.2506 -0.907223"/>
    <general name="left_wrist_pitch_joint" joint="left_wrist_pitch_joint" ctrllimited="false" forcelimited="true" forcerange="-5 5" input="pos" biastype="affine" gainprm="16.7783" biasprm="0 -16.7783 -1.06814"/>
    <general name="left_wrist_yaw_joint" joint="left_wrist_yaw_joint" ctrllimited="false" forcelimited="true" forcerange="-5 5" input="pos" biastype="affine" gainprm="16.7783" biasprm="0 -16.7783 -1.06814"/>
    <general name="right_shoulder_pitch_joint" joint="right_shoulder_pitch_joint" ctrllimited="false" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="14.2506" biasprm="0 -14.2506 -0.907223"/>
    <general name="right_shoulder_roll_joint" joint="right_shoulder_roll_joint" ctrllimited="false" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="14.2506" biasprm="0 -14.2506 -0.907223"/>
    <general name="right_shoulder_yaw_joint" joint="right_shoulder_yaw_joint" ctrllimited="false" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="14.2506" biasprm="0 -14.2506 -0.907223"/>
    <general name="right_elbow_joint" joint="right_elbow_joint" ctrllimited="false" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="14.2506" biasprm="0 -14.2506 -0.907223"/>
    <general name="right_wrist_roll_joint" joint="right_wrist_roll_joint" ctrllimited="false" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="14.2506" biasprm="0 -14.2506 -0.907223"/>
    <general name="right_wrist_pitch_joint" joint="right_wrist_pitch_joint" ctrllimited="false" forcelimited="true" forcerange="-5 5" input="pos" biastype="affine" gainprm="16.7783" biasprm="0 -16.7783 -1.06814"/>
    <general name="right_wrist_yaw_joint" joint="right_wrist_yaw_joint" ctrllimited="false" forcelimited="true" forcerange="-5 5" input="pos" biastype="affine" gainprm="16.7783" biasprm="0 -16.7783 -1.06814"/>
  </actuator>

  <sensor>
    <gyro site="pelvis_imu" name="imu_ang_vel"/>
    <velocimeter site="pelvis_imu" name="imu_lin_vel"/>
    <accelerometer site="pelvis_imu" name="imu_lin_acc"/>
  </sensor>

  <keyframe>
    <key name="stand" qpos="0 0 0.756469 1 0 0 0 -0.312 0 0 0.669 -0.363 0 -0.312 0 0 0.669 -0.363 0 0 0 0 0.2 0.2 0 0.6 0 0 0 0.2 -0.2 0 0.6 0 0 0" ctrl="-0.312 0 0 0.669 -0.363 0 -0.312 0 0 0.669 -0.363 0 0 0 0 0.2 0.2 0 0.6 0 0 0 0.2 -0.2 0 0.6 0 0 0"/>
  </keyframe>
</mujoco>
