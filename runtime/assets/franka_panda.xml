<!--
  Franka Emika Panda (FER) arm + Franka Hand, torque-actuated, primitive collision shapes.

  Kinematics: Franka's published modified-DH (Craig) table
    a     = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]        (a_{i-1}, m)
    d     = [0.333, 0, 0.316, 0, 0.384, 0, 0]           (d_i, m)
    alpha = [0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2]   (alpha_{i-1}, rad)
    flange d = 0.107; hand rotated -45 deg about the flange z; TCP 0.1034 m beyond the flange.
  Every body frame below IS the DH frame i: body pos = (a, -sin(alpha) d, cos(alpha) d),
  body quat = RotX(alpha), hinge about the body z.

  Joint limits: Franka datasheet / control_parameters (Panda):
    q_min = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
    q_max = [ 2.8973,  1.7628,  2.8973, -0.0698,  2.8973,  3.7525,  2.8973]
  Torque limits 87 Nm (J1-J4), 12 Nm (J5-J7).

  Inertial parameters: franka_ros franka_description/robots/common/inertial.yaml, which
  states that they are the identification results of C. Gaz, M. Cognetti, A. Oliva,
  P. Robuffo Giordano, A. De Luca, "Dynamic Identification of the Franka Emika Panda Robot
  With Retrieval of Feasible Parameters Using Penalty-Based Optimization", IEEE RA-L 2019.
  Values are given in the DH link frames at the centre of mass (fullinertia = xx yy zz xy xz yz).
  Hand (0.73 kg) and fingers (0.015 kg) from the same file.

  Pinocchio note (DESIGN 5): every frame the runtime uses (flange, tcp) is a site directly in
  the jointed body panda_link7; gelsight_pad is a site in the jointed left-finger body. The
  joint-less body panda_hand only carries the hand's inertia and geoms.

  World-wide options (timestep, solver, cone, ...) are set by the world builder, so this file
  can be included or attached.
-->
<mujoco model="franka_panda">
  <compiler angle="radian" autolimits="true"/>
  <asset>
    <!-- The fingertip pad (18 x 6 x 18 mm) meets rigid parts as a convex mesh of its box:
         MuJoCo's dedicated box-box collider gives a box part between two pads a contact
         set that flips between one corner and four points from one step to the next, and
         under the stiff contacts that spun a squeezed 10 mm square peg out of the grasp
         (traced: 1 -> 4 -> 1 contacts per pad at 1-16 N, then 900 m/s). The convex
         collider (multi-point CCD) keeps the face contact. A cloth meets the same pad as a
         box (the mesh let a pinched towel bunch up between the pads): the collision bits
         below and in the world builder keep each pad shape to its counterparts. Same
         shape, same contact parameters. -->
    <mesh name="panda_pad_mesh" vertex="-0.009 -0.003 -0.009 -0.009 -0.003 0.009 -0.009 0.003 -0.009 -0.009 0.003 0.009 0.009 -0.003 -0.009 0.009 -0.003 0.009 0.009 0.003 -0.009 0.009 0.003 0.009"/>
  </asset>

  <default>
    <default class="panda">
      <joint armature="0.1" damping="0.1"/>
      <motor ctrllimited="true"/>
      <geom contype="2" conaffinity="1" condim="3" friction="0.5 0.005 0.0001" rgba="0.92 0.92 0.95 1"/>
      <!-- collision bits: robot geoms 2/1; rigid-part pads 8/0 (world geoms carry
           conaffinity bit 8); cloth pads 4/4 (a cloth's flex carries conaffinity bit 4) -->
      <default class="panda_pad">
        <geom friction="1.0 0.005 0.0001" condim="4" priority="1" solref="0.002 1"
              solimp="0.99 0.999 0.0001 0.5 2" rgba="0.15 0.15 0.15 1"
              contype="8" conaffinity="0"/>
        <default class="panda_pad_cloth">
          <geom contype="4" conaffinity="4" group="3"/>
        </default>
      </default>
      <default class="panda_finger">
        <joint armature="0.05" damping="2" range="0 0.04" type="slide" axis="0 1 0"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="panda_link0" childclass="panda">
      <inertial pos="-0.041018 -0.00014 0.049974" mass="0.629769"
                fullinertia="0.00315 0.00388 0.004285 8.2904e-07 0.00015 8.2299e-06"/>
      <geom name="panda_link0_col" type="cylinder" pos="-0.02 0 0.07" size="0.09 0.07"/>

      <body name="panda_link1" pos="0 0 0.333">
        <inertial pos="0.003875 0.002081 -0.04762" mass="4.970684"
                  fullinertia="0.70337 0.70661 0.009117 -0.000139 0.006772 0.019169"/>
        <joint name="panda_joint1" axis="0 0 1" range="-2.8973 2.8973"/>
        <geom name="panda_link1_col" type="capsule" fromto="0 0 -0.19 0 0 -0.07" size="0.06"/>
        <geom name="panda_link1_hub" type="capsule" fromto="0 -0.06 0 0 0.06 0" size="0.06"/>

        <body name="panda_link2" quat="0.7071067811865476 -0.7071067811865476 0 0">
          <inertial pos="-0.003141 -0.02872 0.003495" mass="0.646926"
                    fullinertia="0.007962 0.02811 0.025995 -0.003925 0.010254 0.000704"/>
          <joint name="panda_joint2" axis="0 0 1" range="-1.7628 1.7628"/>
          <geom name="panda_link2_col" type="capsule" fromto="0 -0.06 0 0 -0.2 0" size="0.06"/>

          <body name="panda_link3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865476 0 0">
            <inertial pos="0.027518 0.039252 -0.066502" mass="3.228604"
                      fullinertia="0.037242 0.036155 0.01083 -0.004761 -0.011396 -0.012805"/>
            <joint name="panda_joint3" axis="0 0 1" range="-2.8973 2.8973"/>
            <geom name="panda_link3_col" type="capsule" fromto="0 0 -0.12 0 0 -0.05" size="0.06"/>
            <geom name="panda_link3_hub" type="capsule" fromto="0.0825 0 -0.05 0.0825 0 0.05" size="0.055"/>

            <body name="panda_link4" pos="0.0825 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
              <inertial pos="-0.05317 0.104419 0.027454" mass="3.587895"
                        fullinertia="0.025853 0.019552 0.028323 0.007796 -0.001332 0.008641"/>
              <joint name="panda_joint4" axis="0 0 1" range="-3.0718 -0.0698"/>
              <geom name="panda_link4_hub" type="capsule" fromto="0 0 -0.05 0 0 0.05" size="0.055"/>
              <geom name="panda_link4_col" type="capsule" fromto="-0.0825 0.07 0 -0.0825 0.25 0" size="0.055"/>

              <body name="panda_link5" pos="-0.0825 0.384 0" quat="0.7071067811865476 -0.7071067811865476 0 0">
                <inertial pos="-0.011953 0.041065 -0.038437" mass="1.225946"
                          fullinertia="0.035549 0.029474 0.008627 -0.002117 -0.004037 0.000229"/>
                <joint name="panda_joint5" axis="0 0 1" range="-2.8973 2.8973"/>
                <geom name="panda_link5_col" type="capsule" fromto="0 0.06 -0.12 0 0.06 -0.03" size="0.045"/>
                <geom name="panda_link5_hub" type="capsule" fromto="0 0 -0.06 0 0 0.0" size="0.05"/>

                <body name="panda_link6" quat="0.7071067811865476 0.7071067811865476 0 0">
                  <inertial pos="0.060149 -0.014117 -0.010517" mass="1.666555"
                            fullinertia="0.001964 0.004354 0.005433 0.000109 -0.001158 0.000341"/>
                  <joint name="panda_joint6" axis="0 0 1" range="-0.0175 3.7525"/>
                  <geom name="panda_link6_hub" type="capsule" fromto="0 0 -0.04 0 0 0.01" size="0.045"/>
                  <geom name="panda_link6_col" type="capsule" fromto="0.0 0 0 0.088 0 0" size="0.045"/>

                  <body name="panda_link7" pos="0.088 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
                    <inertial pos="0.010517 -0.004252 0.061597" mass="0.735522"
                              fullinertia="0.012516 0.010027 0.004815 -0.000428 -0.001196 -0.000741"/>
                    <joint name="panda_joint7" axis="0 0 1" range="-2.8973 2.8973"/>
                    <geom name="panda_link7_col" type="cylinder" pos="0 0 0.06" size="0.045 0.04"/>
                    <!-- Frames used by the runtime: sites directly in the jointed link7 body. -->
                    <site name="flange" pos="0 0 0.107" size="0.005" rgba="1 0 0 1"/>
                    <site name="tcp" pos="0 0 0.2104" quat="0.9238795325112867 0 0 -0.3826834323650898"
                          size="0.004" rgba="0 1 0 1"/>

                    <!-- Franka Hand: flange frame rotated -45 deg about z. -->
                    <body name="panda_hand" pos="0 0 0.107" quat="0.9238795325112867 0 0 -0.3826834323650898">
                      <inertial pos="-0.01 0 0.03" mass="0.73" diaginertia="0.001 0.0025 0.0017"/>
                      <geom name="panda_hand_col" type="box" pos="0 0 0.03" size="0.03 0.1 0.025"/>
                    </body>

                    <!-- Fingers: direct children of link7 (hand offset folded in), pads inner
                         face at finger y = 0 so that the opening = q_left + q_right. -->
                    <body name="panda_leftfinger" pos="0 0 0.1654" quat="0.9238795325112867 0 0 -0.3826834323650898">
                      <inertial pos="0 0 0" mass="0.015" diaginertia="2.375e-06 2.375e-06 7.5e-07"/>
                      <joint name="panda_finger_joint1" class="panda_finger"/>
                      <geom name="panda_leftfinger_col" type="box" pos="0 0.009 0.018" size="0.009 0.007 0.018"/>
                      <geom name="panda_leftfinger_pad" class="panda_pad" type="mesh" mesh="panda_pad_mesh" pos="0 0.003 0.045"/>
                      <geom name="panda_leftfinger_pad_cloth" class="panda_pad_cloth" type="box" pos="0 0.003 0.045" size="0.009 0.003 0.009"/>
                      <!-- GelSight pad frame: centre of the left pad's contact surface, z toward the object. -->
                      <site name="gelsight_pad" pos="0 0 0.045" quat="0.7071067811865476 0.7071067811865476 0 0"
                            size="0.003" rgba="0 0 1 1"/>
                    </body>
                    <body name="panda_rightfinger" pos="0 0 0.1654" quat="0.3826834323650898 0 0 0.9238795325112867">
                      <inertial pos="0 0 0" mass="0.015" diaginertia="2.375e-06 2.375e-06 7.5e-07"/>
                      <joint name="panda_finger_joint2" class="panda_finger"/>
                      <geom name="panda_rightfinger_col" type="box" pos="0 0.009 0.018" size="0.009 0.007 0.018"/>
                      <geom name="panda_rightfinger_pad" class="panda_pad" type="mesh" mesh="panda_pad_mesh" pos="0 0.003 0.045"/>
                      <geom name="panda_rightfinger_pad_cloth" class="panda_pad_cloth" type="box" pos="0 0.003 0.045" size="0.009 0.003 0.009"/>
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

  <tendon>
    <!-- length = q_left + q_right = opening width (m) -->
    <fixed name="panda_gripper_width">
      <joint joint="panda_finger_joint1" coef="1"/>
      <joint joint="panda_finger_joint2" coef="1"/>
    </fixed>
  </tendon>

  <equality>
    <joint name="panda_finger_coupling" joint1="panda_finger_joint2" joint2="panda_finger_joint1"
           polycoef="0 1 0 0 0" solref="0.005 1"/>
  </equality>

  <actuator>
    <motor name="panda_motor1" joint="panda_joint1" class="panda" ctrlrange="-87 87"/>
    <motor name="panda_motor2" joint="panda_joint2" class="panda" ctrlrange="-87 87"/>
    <motor name="panda_motor3" joint="panda_joint3" class="panda" ctrlrange="-87 87"/>
    <motor name="panda_motor4" joint="panda_joint4" class="panda" ctrlrange="-87 87"/>
    <motor name="panda_motor5" joint="panda_joint5" class="panda" ctrlrange="-12 12"/>
    <motor name="panda_motor6" joint="panda_joint6" class="panda" ctrlrange="-12 12"/>
    <motor name="panda_motor7" joint="panda_joint7" class="panda" ctrlrange="-12 12"/>
    <!-- Position servo on the opening width (ctrl in m), force-limited to the 70 N class:
         force = kp (ctrl - width) - kv d(width)/dt, clipped to forcerange (per jaw). -->
    <general name="panda_gripper" tendon="panda_gripper_width" ctrlrange="0 0.08" forcerange="-70 70"
             gaintype="fixed" gainprm="20000" biastype="affine" biasprm="0 -20000 -200"/>
  </actuator>
</mujoco>
