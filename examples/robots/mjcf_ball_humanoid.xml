<mujoco model="mjcf_ball_humanoid">
  <!-- The MJCF example humanoid (mjcf_humanoid.xml) with ball joints at the hips and
       the shoulders: each is one rotation of at most the range's upper bound from its
       rest orientation, turned by three motors, one per axis of the child frame (gear
       direction times control range is the torque limit about that axis). The other
       joints are hinges as in mjcf_humanoid.xml. -->
  <compiler angle="degree" inertiafromgeom="true"/>
  <option gravity="0 0 -9.81"/>
  <default>
    <joint type="hinge" limited="true" damping="1"/>
    <geom type="capsule" contype="1" conaffinity="1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
    <default class="ankle">
      <joint range="-45 45" stiffness="0"/>
    </default>
    <default class="foot">
      <geom type="box" density="800"/>
    </default>
  </default>
  <worldbody>
    <body name="torso" pos="0 0 1.16">
      <freejoint name="root"/>
      <geom name="chest" fromto="0 -0.08 0.12 0 0.08 0.12" size="0.09"/>
      <geom name="belly" fromto="0 -0.07 -0.04 0 0.07 -0.04" size="0.08"/>
      <geom name="head" type="sphere" pos="0 0 0.36" size="0.1"/>
      <site name="head" pos="0 0 0.36"/>
      <body name="pelvis" pos="0 0 -0.2">
        <joint name="waist_z" axis="0 0 1" pos="0 0 0.1" range="-45 45"/>
        <joint name="waist_y" axis="0 1 0" pos="0 0 0.1" range="-30 75"/>
        <geom name="hips" fromto="0 -0.08 0 0 0.08 0" size="0.09"/>
        <body name="left_thigh" pos="0 0.1 -0.05">
          <joint name="left_hip" type="ball" range="0 100"/>
          <geom name="left_thigh" fromto="0 0 0 0 0 -0.36" size="0.06"/>
          <body name="left_shin" pos="0 0 -0.41">
            <joint name="left_knee" axis="0 1 0" range="0 150"/>
            <geom name="left_shin" fromto="0 0 0 0 0 -0.32" size="0.045"/>
            <body name="left_foot" pos="0 0 -0.39">
              <joint name="left_ankle_y" class="ankle" axis="0 1 0"/>
              <joint name="left_ankle_x" class="ankle" axis="1 0 0" range="-30 30"/>
              <geom name="left_foot" class="foot" pos="0.04 0 -0.03" size="0.11 0.045 0.02"/>
              <site name="left_sole" pos="0.04 0 -0.05"/>
            </body>
          </body>
        </body>
        <body name="right_thigh" pos="0 -0.1 -0.05">
          <joint name="right_hip" type="ball" range="0 100"/>
          <geom name="right_thigh" fromto="0 0 0 0 0 -0.36" size="0.06"/>
          <body name="right_shin" pos="0 0 -0.41">
            <joint name="right_knee" axis="0 1 0" range="0 150"/>
            <geom name="right_shin" fromto="0 0 0 0 0 -0.32" size="0.045"/>
            <body name="right_foot" pos="0 0 -0.39">
              <joint name="right_ankle_y" class="ankle" axis="0 1 0"/>
              <joint name="right_ankle_x" class="ankle" axis="1 0 0" range="-30 30"/>
              <geom name="right_foot" class="foot" pos="0.04 0 -0.03" size="0.11 0.045 0.02"/>
              <site name="right_sole" pos="0.04 0 -0.05"/>
            </body>
          </body>
        </body>
      </body>
      <body name="left_upper_arm" pos="0 0.24 0.14">
        <joint name="left_shoulder" type="ball" pos="0 0 0.02" range="0 150"/>
        <geom name="left_upper_arm" fromto="0 0 0 0 0 -0.26" size="0.04"/>
        <body name="left_forearm" pos="0 0 -0.3">
          <joint name="left_elbow" axis="0 1 0" range="-130 0"/>
          <geom name="left_forearm" fromto="0 0 0 0 0 -0.22" size="0.035"/>
          <geom name="left_fist" type="sphere" pos="0 0 -0.27" size="0.04"/>
          <site name="left_hand" pos="0 0 -0.27"/>
        </body>
      </body>
      <body name="right_upper_arm" pos="0 -0.24 0.14">
        <joint name="right_shoulder" type="ball" pos="0 0 0.02" range="0 150"/>
        <geom name="right_upper_arm" fromto="0 0 0 0 0 -0.26" size="0.04"/>
        <body name="right_forearm" pos="0 0 -0.3">
          <joint name="right_elbow" axis="0 1 0" range="-130 0"/>
          <geom name="right_forearm" fromto="0 0 0 0 0 -0.22" size="0.035"/>
          <geom name="right_fist" type="sphere" pos="0 0 -0.27" size="0.04"/>
          <site name="right_hand" pos="0 0 -0.27"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="waist_z" joint="waist_z" gear="150"/>
    <motor name="waist_y" joint="waist_y" gear="150"/>
    <motor name="left_hip_x" joint="left_hip" gear="200 0 0"/>
    <motor name="left_hip_y" joint="left_hip" gear="0 250 0"/>
    <motor name="left_hip_z" joint="left_hip" gear="0 0 150"/>
    <motor name="left_knee" joint="left_knee" gear="250"/>
    <motor name="left_ankle_y" joint="left_ankle_y" gear="120"/>
    <motor name="left_ankle_x" joint="left_ankle_x" gear="80"/>
    <motor name="right_hip_x" joint="right_hip" gear="200 0 0"/>
    <motor name="right_hip_y" joint="right_hip" gear="0 250 0"/>
    <motor name="right_hip_z" joint="right_hip" gear="0 0 150"/>
    <motor name="right_knee" joint="right_knee" gear="250"/>
    <motor name="right_ankle_y" joint="right_ankle_y" gear="120"/>
    <motor name="right_ankle_x" joint="right_ankle_x" gear="80"/>
    <motor name="left_shoulder_x" joint="left_shoulder" gear="60 0 0"/>
    <motor name="left_shoulder_y" joint="left_shoulder" gear="0 60 0"/>
    <motor name="left_shoulder_z" joint="left_shoulder" gear="0 0 40"/>
    <motor name="left_elbow" joint="left_elbow" gear="40"/>
    <motor name="right_shoulder_x" joint="right_shoulder" gear="60 0 0"/>
    <motor name="right_shoulder_y" joint="right_shoulder" gear="0 60 0"/>
    <motor name="right_shoulder_z" joint="right_shoulder" gear="0 0 40"/>
    <motor name="right_elbow" joint="right_elbow" gear="40"/>
  </actuator>
  <keyframe>
    <key name="stand" qpos="0 0 1.16 1 0 0 0 0 0 0.9847265389049334 0 -0.17410813759359595 0 0.7 -0.35 0 0.9847265389049334 0 -0.17410813759359595 0 0.7 -0.35 0 0.9950041652780258 0.09983341664682815 0 0 -0.4 0.9950041652780258 -0.09983341664682815 0 0 -0.4"/>
  </keyframe>
</mujoco>
