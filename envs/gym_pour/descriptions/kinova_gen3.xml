<!--
  Kinova Gen3 7-DoF: the one description of this arm in lerobot-particle.
  gym_pour builds its MuJoCo arm from this file; the planner (lerobot_particle.planning.kinematics,
  pytorch-kinematics) reads the same file. Nothing else types a kinematic constant of the arm.

  Kinematics: the Gen3 user guide's classic DH table, base -> frame 0 = RotX(pi), then
  T_{i-1,i} = RotZ(q + theta_i) TransZ(d) TransX(a) RotX(alpha), (alpha, a, d, theta) per joint
  (rad, m): d = -0.2848 -0.0118 -0.4208 -0.0128 -0.3143 0 -0.1674, alpha = pi/2 (joints 1-6) and pi
  (joint 7), theta = 0 (joint 1) and pi (joints 2-7), a = 0; each body below is one row, its hinge
  the z axis. Joint limits (rad): joints 2, 4, 6 +-2.2497, +-2.5796, +-2.0996; 1, 3, 5, 7 continuous.
  Motors: the maker's torque limits (Nm). Hand: a Robotiq 2F-85 style gripper, "tcp" = the fingertip
  pads' centre 0.13 m past the tool interface.
  finger_left / finger_right: the pads (palm top at 0.085 m, pads 0.095-0.155 m: a bottle of up to
  4.5 cm radius held on the TCP clears the palm). In gym_pour's full task they become the gripper's
  two sliding fingers (robots.GripperSpec); in the lifted protocol their y is set to +-(bottle
  radius + 9 mm) and the held bottle becomes a child body of "hand".
  Keyframe "home": a comfortable posture (seeds the start-posture IK).
  Mounting: "robot_base" stands 0.15 m behind the world origin (x = -0.15; the grid is 0.67 m (row 2)
  and 0.47 m (row 1) in front of it). At x = 0 a bottle in row 2, held horizontally from behind, put
  the wrist centre (0.30 m behind the TCP) 0.25 m from the shoulder: the arm folded to joint 4's
  limit and joint 6 bent to 1.65-2.09 rad of its 2.0996 at the start, and the oracle's transport
  ran it into the limit. Mounted back, joint 6 keeps >= 0.42 rad margin on the row-2 pours.
  Numbers are written as the rows evaluate (e.g. d cos(pi/2) = 1.9e-17, quaternions to 9 digits), so
  that the links compile bit-identical to those of the generator the results before commit 7c72d43
  were measured with; those results had the base at the world origin (this mounting came after).
-->
<mujoco model="kinova_gen3">
  <compiler angle="radian" autolimits="true" />
  <default>
    <default class="arm">
      <geom contype="2" conaffinity="1" rgba="0.92 0.92 0.95 1" condim="3" />
    </default>
  </default>
  <worldbody>
    <body name="robot_base" pos="-0.15 0 0">
      <geom name="robot_base_geom" type="cylinder" size="0.07 0.03" pos="0 0 0.03" class="arm" mass="4" />
      <body name="link1" pos="0 0 0" quat="6.123234e-17 1 0 0">
        <joint name="joint1" type="hinge" axis="0 0 1" armature="0.1" damping="0.2" />
        <geom name="link1_geom" type="capsule" fromto="0 0 0 0 0 -0.2848" size="0.05" class="arm" mass="1.104" />
        <geom name="link1_housing" type="capsule" fromto="0 0 -0.05 0 0 0.05" size="0.05" class="arm" mass="0.276" />
        <body name="link2" pos="0 0 -0.2848" quat="4.32978028e-17 4.32978028e-17 -0.707106781 0.707106781">
          <joint name="joint2" type="hinge" axis="0 0 1" range="-2.2497 2.2497" armature="0.1" damping="0.2" />
          <geom name="link2_geom" type="capsule" fromto="0 0 0 0 0 -0.0118" size="0.05" class="arm" mass="0.928" />
          <geom name="link2_housing" type="capsule" fromto="0 0 -0.05 0 0 0.05" size="0.05" class="arm" mass="0.232" />
          <body name="link3" pos="0 0 -0.0118" quat="4.32978028e-17 4.32978028e-17 -0.707106781 0.707106781">
            <joint name="joint3" type="hinge" axis="0 0 1" armature="0.1" damping="0.2" />
            <geom name="link3_geom" type="capsule" fromto="0 0 0 0 0 -0.4208" size="0.045" class="arm" mass="0.928" />
            <geom name="link3_housing" type="capsule" fromto="0 0 -0.045 0 0 0.045" size="0.045" class="arm" mass="0.232" />
            <body name="link4" pos="0 0 -0.4208" quat="4.32978028e-17 4.32978028e-17 -0.707106781 0.707106781">
              <joint name="joint4" type="hinge" axis="0 0 1" range="-2.5796 2.5796" armature="0.1" damping="0.2" />
              <geom name="link4_geom" type="capsule" fromto="0 0 0 0 0 -0.0128" size="0.045" class="arm" mass="0.744" />
              <geom name="link4_housing" type="capsule" fromto="0 0 -0.045 0 0 0.045" size="0.045" class="arm" mass="0.186" />
              <body name="link5" pos="0 0 -0.0128" quat="4.32978028e-17 4.32978028e-17 -0.707106781 0.707106781">
                <joint name="joint5" type="hinge" axis="0 0 1" armature="0.05" damping="0.2" />
                <geom name="link5_geom" type="capsule" fromto="0 0 0 0 0 -0.3143" size="0.04" class="arm" mass="0.544" />
                <geom name="link5_housing" type="capsule" fromto="0 0 -0.04 0 0 0.04" size="0.04" class="arm" mass="0.136" />
                <body name="link6" pos="0 0 -0.3143" quat="4.32978028e-17 4.32978028e-17 -0.707106781 0.707106781">
                  <joint name="joint6" type="hinge" axis="0 0 1" range="-2.0996 2.0996" armature="0.05" damping="0.2" />
                  <geom name="link6_housing" type="capsule" fromto="0 0 -0.04 0 0 0.04" size="0.04" class="arm" mass="0.68" />
                  <body name="link7" pos="0 0 0" quat="4.32978028e-17 4.32978028e-17 -0.707106781 0.707106781">
                    <joint name="joint7" type="hinge" axis="0 0 1" armature="0.05" damping="0.2" />
                    <geom name="link7_geom" type="capsule" fromto="0 0 0 0 0 -0.1674" size="0.04" class="arm" mass="0.4" />
                    <geom name="link7_housing" type="capsule" fromto="0 0 -0.04 0 0 0.04" size="0.04" class="arm" mass="0.1" />
                    <body name="flange" pos="0 0 -0.1674" quat="6.123234e-17 1 0 0">
                      <body name="hand" quat="1 0 0 0">
                        <geom name="hand_coupling" type="cylinder" size="0.04 0.02" pos="0 0 0.02" class="arm" mass="0.3" />
                        <geom name="hand_palm" type="box" size="0.03 0.045 0.0225" pos="0 0 0.0625" class="arm" mass="0.46" />
                        <geom name="finger_left" type="box" size="0.011 0.008 0.03" pos="0 0.045 0.125" class="arm" mass="0.05" />
                        <geom name="finger_right" type="box" size="0.011 0.008 0.03" pos="0 -0.045 0.125" class="arm" mass="0.05" />
                        <site name="tcp" pos="0 0 0.13" size="0.005" rgba="1 0 0 1" group="3" />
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
  <actuator>
    <motor name="motor1" joint="joint1" ctrlrange="-39 39" />
    <motor name="motor2" joint="joint2" ctrlrange="-39 39" />
    <motor name="motor3" joint="joint3" ctrlrange="-39 39" />
    <motor name="motor4" joint="joint4" ctrlrange="-39 39" />
    <motor name="motor5" joint="joint5" ctrlrange="-9 9" />
    <motor name="motor6" joint="joint6" ctrlrange="-9 9" />
    <motor name="motor7" joint="joint7" ctrlrange="-9 9" />
  </actuator>
  <keyframe>
    <key name="home" qpos="0.0 0.26 3.141592653589793 -2.27 0.0 0.96 1.5707963267948966" />
  </keyframe>
</mujoco>
