<!--
  Franka Emika Panda (7 joints): the one description of this arm in lerobot-particle.
  gym_pour builds its MuJoCo arm from this file; the planner (lerobot_particle.planning.kinematics,
  pytorch-kinematics) reads the same file. Nothing else types a kinematic constant of the arm.

  Kinematics: the maker's modified (Craig) DH table, T_{i-1,i} = RotX(alpha) TransX(a) RotZ(q) TransZ(d),
  (a, d, alpha) per joint (m, rad): (0, 0.333, 0) (0, 0, -pi/2) (0, 0.316, pi/2) (0.0825, 0, pi/2)
  (-0.0825, 0.384, -pi/2) (0, 0, pi/2) (0.088, 0, pi/2), flange d = 0.107; each body below is one row
  (pos = (a, -d sin(alpha), d cos(alpha)), quat = RotX(alpha)), its hinge the z axis.
  Joint limits: Franka FCI "Limits for Panda" (rad). Motors: the maker's torque limits (Nm).
  Hand: frame turned -pi/4 about the flange z axis; "tcp" = grasp centre 0.1034 m along it.
  Links are capsules between joint origins (+ a housing along each axis), masses approximate the
  maker's data; class "arm" geoms touch the scene and grains, not each other.
  finger_left / finger_right: the pads. In gym_pour's full task they become the Franka Hand's two
  sliding fingers (robots.GripperSpec); in the lifted protocol their y is set to +-(bottle radius
  + 9 mm) and the held bottle becomes a child body of "hand".
  Keyframe "home": a comfortable posture (seeds the start-posture IK).
  Numbers are written as the rows evaluate (e.g. d cos(pi/2) = 1.9e-17, quaternions to 9 digits), so
  that the arm compiles bit-identical to the one every published result was measured with.
-->
<mujoco model="franka_panda">
  <compiler angle="radian" autolimits="true" />
  <default>
    <default class="arm">
      <geom contype="2" conaffinity="1" rgba="0.92 0.92 0.95 1" condim="3" />
    </default>
  </default>
  <worldbody>
    <body name="robot_base" pos="0 0 0">
      <geom name="robot_base_geom" type="cylinder" size="0.07 0.03" pos="0 0 0.03" class="arm" mass="4" />
      <body name="link1" pos="0 -0 0.333" quat="1 0 0 0">
        <joint name="joint1" type="hinge" axis="0 0 1" range="-2.8973 2.8973" armature="0.1" damping="0.2" />
        <geom name="link1_housing" type="capsule" fromto="0 0 -0.06 0 0 0.06" size="0.06" class="arm" mass="4.97" />
        <body name="link2" pos="0 0 0" quat="0.707106781 -0.707106781 -0 -0">
          <joint name="joint2" type="hinge" axis="0 0 1" range="-1.7628 1.7628" armature="0.1" damping="0.2" />
          <geom name="link2_geom" type="capsule" fromto="0 0 0 0 -0.316 1.93494194e-17" size="0.06" class="arm" mass="0.52" />
          <geom name="link2_housing" type="capsule" fromto="0 0 -0.06 0 0 0.06" size="0.06" class="arm" mass="0.13" />
          <body name="link3" pos="0 -0.316 1.93494194e-17" quat="0.707106781 0.707106781 0 0">
            <joint name="joint3" type="hinge" axis="0 0 1" range="-2.8973 2.8973" armature="0.1" damping="0.2" />
            <geom name="link3_geom" type="capsule" fromto="0 0 0 0.0825 -0 0" size="0.055" class="arm" mass="2.584" />
            <geom name="link3_housing" type="capsule" fromto="0 0 -0.055 0 0 0.055" size="0.055" class="arm" mass="0.646" />
            <body name="link4" pos="0.0825 -0 0" quat="0.707106781 0.707106781 0 0">
              <joint name="joint4" type="hinge" axis="0 0 1" range="-3.0718 -0.0698" armature="0.1" damping="0.2" />
              <geom name="link4_geom" type="capsule" fromto="0 0 0 -0.0825 0.384 2.35132185e-17" size="0.055" class="arm" mass="2.872" />
              <geom name="link4_housing" type="capsule" fromto="0 0 -0.055 0 0 0.055" size="0.055" class="arm" mass="0.718" />
              <body name="link5" pos="-0.0825 0.384 2.35132185e-17" quat="0.707106781 -0.707106781 -0 -0">
                <joint name="joint5" type="hinge" axis="0 0 1" range="-2.8973 2.8973" armature="0.05" damping="0.2" />
                <geom name="link5_housing" type="capsule" fromto="0 0 -0.05 0 0 0.05" size="0.05" class="arm" mass="1.23" />
                <body name="link6" pos="0 -0 0" quat="0.707106781 0.707106781 0 0">
                  <joint name="joint6" type="hinge" axis="0 0 1" range="-0.0175 3.7525" armature="0.05" damping="0.2" />
                  <geom name="link6_geom" type="capsule" fromto="0 0 0 0.088 -0 0" size="0.045" class="arm" mass="1.336" />
                  <geom name="link6_housing" type="capsule" fromto="0 0 -0.045 0 0 0.045" size="0.045" class="arm" mass="0.334" />
                  <body name="link7" pos="0.088 -0 0" quat="0.707106781 0.707106781 0 0">
                    <joint name="joint7" type="hinge" axis="0 0 1" range="-2.8973 2.8973" armature="0.05" damping="0.2" />
                    <geom name="link7_geom" type="capsule" fromto="0 0 0 0 -0 0.107" size="0.04" class="arm" mass="0.592" />
                    <geom name="link7_housing" type="capsule" fromto="0 0 -0.04 0 0 0.04" size="0.04" class="arm" mass="0.148" />
                    <body name="flange" pos="0 -0 0.107" quat="1 0 0 0">
                      <body name="hand" quat="0.923879533 0 0 -0.382683432">
                        <geom name="hand_palm" type="box" size="0.025 0.1 0.03" pos="0 0 0.03" class="arm" mass="0.584" />
                        <geom name="hand_flange" type="cylinder" size="0.04 0.01" pos="0 0 0.005" class="arm" mass="0.05" />
                        <geom name="finger_left" type="box" size="0.011 0.008 0.0337" pos="0 0.045 0.0757" class="arm" mass="0.05" />
                        <geom name="finger_right" type="box" size="0.011 0.008 0.0337" pos="0 -0.045 0.0757" class="arm" mass="0.05" />
                        <site name="tcp" pos="0 0 0.1034" size="0.005" rgba="1 0 0 1" group="3" />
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
    <motor name="motor1" joint="joint1" ctrlrange="-87 87" />
    <motor name="motor2" joint="joint2" ctrlrange="-87 87" />
    <motor name="motor3" joint="joint3" ctrlrange="-87 87" />
    <motor name="motor4" joint="joint4" ctrlrange="-87 87" />
    <motor name="motor5" joint="joint5" ctrlrange="-12 12" />
    <motor name="motor6" joint="joint6" ctrlrange="-12 12" />
    <motor name="motor7" joint="joint7" ctrlrange="-12 12" />
  </actuator>
  <keyframe>
    <key name="home" qpos="0.0 -0.3 0.0 -2.2 0.0 2.0 0.785" />
  </keyframe>
</mujoco>
