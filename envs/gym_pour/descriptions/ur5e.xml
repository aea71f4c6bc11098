<!--
  Universal Robots UR5e (6 joints): the one description of this arm in lerobot-particle.
  gym_pour builds its MuJoCo arm from this file; the planner (lerobot_particle.planning.kinematics,
  pytorch-kinematics) reads the same file. Nothing else types a kinematic constant of the arm.

  Kinematics: UR's published classic DH table ("Parameters for calculations of kinematics and
  dynamics", e-Series), T_{i-1,i} = RotZ(q) TransZ(d) TransX(a) RotX(alpha), (a, d, alpha) per joint
  (m, rad): (0, 0.1625, pi/2) (-0.425, 0, 0) (-0.3922, 0, 0) (0, 0.1333, pi/2) (0, 0.0997, -pi/2)
  (0, 0.0996, 0); each body below is one row (pos = (a, 0, d) of the previous row, quat = RotX(alpha)),
  its hinge the z axis. Link masses: the same table's (3.761, 8.058, 2.846, 1.37, 1.3, 0.365 kg).
  Joint limits: ROS-Industrial ur_description (ur5e): +-2 pi, the elbow (joint 3) +-pi.
  Motors: UR5e torque limits 150 Nm (joints 1-3, size 3), 28 Nm (joints 4-6, size 1).
  Hand: a Robotiq 2F-85 style gripper on the tool flange, "tcp" = the fingertip pads' centre 0.13 m
  past it. Links are capsules between joint origins (+ a housing along each axis); class "arm"
  geoms touch the scene and grains, not each other.
  finger_left / finger_right: the pads (palm top at 0.085 m, pads 0.095-0.155 m: a bottle of up to
  4.5 cm radius held on the TCP clears the palm). In gym_pour's full task they become the gripper's
  two sliding fingers (robots.GripperSpec); in the lifted protocol their y is set to +-(bottle
  radius + 9 mm) and the held bottle becomes a child body of "hand".
  Keyframe "home": a comfortable posture (seeds the start-posture IK).
  Mounting: robot_base stands 0.30 m behind the Franka's (x = -0.30 m): with the grasp from behind,
  the bottles of row 1 in front of the base are otherwise too close for the wrist (at x = 0, 4 of the
  24 grid starts had no IK solution), and at x = -0.15 m a bottle carried from row 2 toward a cup in
  row 1 folds the elbow until the wrist cannot follow (27 of 96 policy trials lost to "tracking").
  The planner reads the mounting from this file too.
-->
<mujoco model="ur5e">
  <compiler angle="radian" autolimits="true" />
  <default>
    <default class="arm">
      <geom contype="2" conaffinity="1" rgba="0.92 0.92 0.95 1" condim="3" />
    </default>
  </default>
  <worldbody>
    <body name="robot_base" pos="-0.30 0 0">
      <geom name="robot_base_geom" type="cylinder" size="0.075 0.03" pos="0 0 0.03" class="arm" mass="4" />
      <body name="link1" pos="0 0 0" quat="1 0 0 0">
        <joint name="joint1" type="hinge" axis="0 0 1" range="-6.28318531 6.28318531" armature="0.1" damping="0.2" />
        <geom name="link1_geom" type="capsule" fromto="0 0 0 0 0 0.1625" size="0.06" class="arm" mass="3.009" />
        <geom name="link1_housing" type="capsule" fromto="0 0 -0.06 0 0 0.06" size="0.06" class="arm" mass="0.7522" />
        <body name="link2" pos="0 0 0.1625" quat="0.707106781 0.707106781 0 0">
          <joint name="joint2" type="hinge" axis="0 0 1" range="-6.28318531 6.28318531" armature="0.1" damping="0.2" />
          <geom name="link2_geom" type="capsule" fromto="0 0 0 -0.425 0 0" size="0.055" class="arm" mass="6.446" />
          <geom name="link2_housing" type="capsule" fromto="0 0 -0.055 0 0 0.055" size="0.055" class="arm" mass="1.612" />
          <body name="link3" pos="-0.425 0 0" quat="1 0 0 0">
            <joint name="joint3" type="hinge" axis="0 0 1" range="-3.14159265 3.14159265" armature="0.1" damping="0.2" />
            <geom name="link3_geom" type="capsule" fromto="0 0 0 -0.3922 0 0" size="0.045" class="arm" mass="2.277" />
            <geom name="link3_housing" type="capsule" fromto="0 0 -0.045 0 0 0.045" size="0.045" class="arm" mass="0.5692" />
            <body name="link4" pos="-0.3922 0 0" quat="1 0 0 0">
              <joint name="joint4" type="hinge" axis="0 0 1" range="-6.28318531 6.28318531" armature="0.05" damping="0.2" />
              <geom name="link4_geom" type="capsule" fromto="0 0 0 0 0 0.1333" size="0.04" class="arm" mass="1.096" />
              <geom name="link4_housing" type="capsule" fromto="0 0 -0.04 0 0 0.04" size="0.04" class="arm" mass="0.274" />
              <body name="link5" pos="0 0 0.1333" quat="0.707106781 0.707106781 0 0">
                <joint name="joint5" type="hinge" axis="0 0 1" range="-6.28318531 6.28318531" armature="0.05" damping="0.2" />
                <geom name="link5_geom" type="capsule" fromto="0 0 0 0 0 0.0997" size="0.04" class="arm" mass="1.04" />
                <geom name="link5_housing" type="capsule" fromto="0 0 -0.04 0 0 0.04" size="0.04" class="arm" mass="0.26" />
                <body name="link6" pos="0 0 0.0997" quat="0.707106781 -0.707106781 0 0">
                  <joint name="joint6" type="hinge" axis="0 0 1" range="-6.28318531 6.28318531" armature="0.05" damping="0.2" />
                  <geom name="link6_geom" type="capsule" fromto="0 0 0 0 0 0.0996" size="0.04" class="arm" mass="0.292" />
                  <geom name="link6_housing" type="capsule" fromto="0 0 -0.04 0 0 0.04" size="0.04" class="arm" mass="0.073" />
                  <body name="flange" pos="0 0 0.0996" quat="1 0 0 0">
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
  </worldbody>
  <actuator>
    <motor name="motor1" joint="joint1" ctrlrange="-150 150" />
    <motor name="motor2" joint="joint2" ctrlrange="-150 150" />
    <motor name="motor3" joint="joint3" ctrlrange="-150 150" />
    <motor name="motor4" joint="joint4" ctrlrange="-28 28" />
    <motor name="motor5" joint="joint5" ctrlrange="-28 28" />
    <motor name="motor6" joint="joint6" ctrlrange="-28 28" />
  </actuator>
  <keyframe>
    <key name="home" qpos="0.0 -1.75 -2.27 -2.25 -1.5707963267948966 -1.5707963267948966" />
  </keyframe>
</mujoco>
