<!-- A stand-up e-scooter (Xiaomi M365 / Segway-Ninebot class) with a standing 75 kg rider.
     SI units, radians. Frames: x forward, y left, z up; the deck frame sits on the rear axle.
     Every number is sourced in README.md; the inertias come from scripts/scooter_inertia.py. -->
<mujoco model="scooter">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="scooter">
      <joint damping="0" armature="0"/>
      <!-- contact bits: 1 ground/kerbs, 2 scooter, 4 rider, 8 pedestrians (see README.md) -->
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <geom group="3" contype="2" conaffinity="9" density="0" rgba="0.6 0.2 0.2 0.4"/>
        <default class="tyre">
          <!-- an ellipsoid (rolling radius 0.11 m, half width 0.025 m): near a torus at the contact -->
          <geom type="ellipsoid" size="0.11 0.025 0.11" friction="0.9 0.005 0.0001"/>
        </default>
      </default>
      <default class="rider_collision">
        <geom group="3" contype="4" conaffinity="9" density="0" rgba="0.2 0.2 0.6 0.4"/>
        <default class="foot">
          <!-- the support foot: normal force only (the rider steps along; see README.md) -->
          <geom type="sphere" size="0.04" condim="1" priority="1"/>
        </default>
      </default>
      <default class="skin">
        <geom contype="0" conaffinity="0" group="2" density="0" rgba="0.85 0.66 0.53 1"/>
      </default>
      <default class="cloth">
        <geom contype="0" conaffinity="0" group="2" density="0" rgba="0.15 0.3 0.55 1"/>
      </default>
      <default class="trousers">
        <geom contype="0" conaffinity="0" group="2" density="0" rgba="0.2 0.2 0.25 1"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="frame" rgba="0.12 0.12 0.13 1" specular="0.4"/>
    <material name="rubber" rgba="0.03 0.03 0.03 1"/>
    <material name="alloy" rgba="0.7 0.7 0.72 1" specular="0.6"/>
    <material name="accent" rgba="0.85 0.15 0.1 1"/>
  </asset>

  <worldbody>
    <body name="deck" pos="0 0 0.11" childclass="scooter">
      <freejoint name="root"/>
      <!-- 7.8 kg: deck + battery 5.6, neck 0.8, hub-motor stator 0.8, fender/stand/lights 0.6 -->
      <inertial pos="0.3636 0 0.0428" mass="7.8" fullinertia="0.025364 0.47464 0.4726 0 -0.013045 0"/>
      <geom name="deck_collision" class="collision" type="box" pos="0.40 0 0.03" size="0.28 0.075 0.02"/>
      <geom name="neck_collision" class="collision" type="capsule" fromto="0.66 0 0.03 0.83 0 0.19" size="0.03"/>
      <geom name="deck_visual" class="visual" type="box" pos="0.40 0 0.03" size="0.28 0.075 0.02" material="frame"/>
      <geom name="deck_grip" class="visual" type="box" pos="0.40 0 0.0505" size="0.25 0.065 0.0005" material="rubber"/>
      <geom name="neck_visual" class="visual" type="capsule" fromto="0.66 0 0.03 0.83 0 0.19" size="0.03" material="frame"/>
      <geom name="fender_visual" class="visual" type="box" pos="0 0 0.13" euler="0 0.1 0" size="0.12 0.045 0.006" material="frame"/>
      <geom name="tail_light" class="visual" type="box" pos="-0.12 0 0.12" size="0.008 0.03 0.01" material="accent"/>
      <camera name="side" mode="track" pos="0.4 -3.2 1.0" xyaxes="1 0 0 0 0.15 1"/>

      <body name="rear_wheel">
        <!-- hub motor rotor + tyre -->
        <inertial pos="0 0 0" mass="1.5" fullinertia="0.0046687 0.0084375 0.0046687 0 0 0"/>
        <joint name="rear_wheel" type="hinge" axis="0 1 0" frictionloss="0.5"/>
        <geom name="rear_tyre" class="tyre"/>
        <geom name="rear_tyre_visual" class="visual" type="cylinder" euler="1.5707963 0 0" size="0.11 0.024" material="rubber"/>
        <geom name="rear_hub_visual" class="visual" type="cylinder" euler="1.5707963 0 0" size="0.075 0.03" material="alloy"/>
      </body>

      <!-- steering head: hinge raked 11 deg from vertical through the front axle (trail 0.021 m) -->
      <body name="fork" pos="0.87 0 0">
        <inertial pos="-0.1142 0 0.5877" mass="2.3" fullinertia="0.22528 0.22367 0.018213 0 0.041786 0"/>
        <joint name="steer" type="hinge" axis="-0.190809 0 0.981627" range="-0.7 0.7" damping="0.5"/>
        <geom name="stem_collision" class="collision" type="capsule" fromto="-0.0229 0 0.1178 -0.1794 0 0.9227" size="0.02"/>
        <geom name="handlebar_collision" class="collision" type="capsule" fromto="-0.1813 -0.22 0.9325 -0.1813 0.22 0.9325" size="0.016"/>
        <geom name="stem_visual" class="visual" type="capsule" fromto="-0.0229 0 0.1178 -0.1794 0 0.9227" size="0.018" material="frame"/>
        <geom name="handlebar_visual" class="visual" type="capsule" fromto="-0.1813 -0.22 0.9325 -0.1813 0.22 0.9325" size="0.012" material="frame"/>
        <geom name="grip_left" class="visual" type="capsule" fromto="-0.1813 0.15 0.9325 -0.1813 0.225 0.9325" size="0.017" material="rubber"/>
        <geom name="grip_right" class="visual" type="capsule" fromto="-0.1813 -0.15 0.9325 -0.1813 -0.225 0.9325" size="0.017" material="rubber"/>
        <geom name="display" class="visual" type="box" pos="-0.175 0 0.945" size="0.03 0.04 0.008" material="alloy"/>
        <geom name="fork_visual" class="visual" type="box" pos="-0.0115 0 0.06" euler="0 -0.192 0" size="0.015 0.035 0.06" material="frame"/>
        <geom name="head_light" class="visual" type="box" pos="0.0 0 0.40" size="0.01 0.025 0.015" rgba="1 1 0.85 1"/>
        <body name="front_wheel">
          <inertial pos="0 0 0" mass="0.9" fullinertia="0.0030675 0.00576 0.0030675 0 0 0"/>
          <joint name="front_wheel" type="hinge" axis="0 1 0" frictionloss="0.5"/>
          <geom name="front_tyre" class="tyre"/>
          <geom name="front_tyre_visual" class="visual" type="cylinder" euler="1.5707963 0 0" size="0.11 0.024" material="rubber"/>
          <geom name="front_hub_visual" class="visual" type="cylinder" euler="1.5707963 0 0" size="0.06 0.026" material="alloy"/>
        </body>
      </body>

      <!-- the rider stands on the deck top (z 0.05 in the deck frame), feet one behind the other -->
      <body name="rider" pos="0.33 0 0.05">
        <!-- 66.45 kg: head, trunk, arms and both thighs (de Leva 1996), 1.75 m stature -->
        <inertial pos="0.0548 -0.0008 1.0524" mass="66.450" fullinertia="7.0576 6.9961 1.2921 -0.097348 -0.44738 -0.023093"/>
        <!-- sideways lean of the whole body over the feet (ankles, knees, hips), positive = left -->
        <joint name="rider_lean" type="hinge" axis="-1 0 0" range="-0.3 0.3" damping="5"/>
        <geom name="torso_collision" class="rider_collision" type="capsule" fromto="0.08 0 1.36 -0.01 0 0.92" size="0.15"/>
        <geom name="head_collision" class="rider_collision" type="sphere" pos="0.10 0 1.60" size="0.10"/>
        <geom name="front_thigh_collision" class="rider_collision" type="capsule" fromto="0.02 0.09 0.84 0.14 0.05 0.50" size="0.065"/>
        <geom name="rear_thigh_collision" class="rider_collision" type="capsule" fromto="-0.03 -0.09 0.84 -0.07 -0.06 0.50" size="0.065"/>
        <geom name="arm_left_collision" class="rider_collision" type="capsule" fromto="0.08 0.18 1.40 0.335 0.21 0.92" size="0.045"/>
        <geom name="arm_right_collision" class="rider_collision" type="capsule" fromto="0.08 -0.18 1.40 0.335 -0.21 0.92" size="0.045"/>
        <geom name="head" class="skin" type="sphere" pos="0.10 0 1.60" size="0.10"/>
        <geom name="helmet" class="visual" type="ellipsoid" pos="0.095 0 1.655" size="0.125 0.11 0.075" material="accent"/>
        <geom name="neck" class="skin" type="capsule" fromto="0.09 0 1.42 0.095 0 1.52" size="0.045"/>
        <geom name="torso" class="cloth" type="capsule" fromto="0.075 0 1.30 0.0 0 0.98" size="0.14"/>
        <geom name="shoulders" class="cloth" type="capsule" fromto="0.08 -0.17 1.39 0.08 0.17 1.39" size="0.06"/>
        <geom name="pelvis" class="trousers" type="capsule" fromto="-0.005 -0.10 0.90 -0.005 0.10 0.90" size="0.09"/>
        <geom name="upper_arm_left" class="cloth" type="capsule" fromto="0.08 0.18 1.40 0.19 0.24 1.14" size="0.045"/>
        <geom name="forearm_left" class="skin" type="capsule" fromto="0.19 0.24 1.14 0.335 0.21 0.92" size="0.035"/>
        <geom name="hand_left" class="skin" type="sphere" pos="0.355 0.20 0.89" size="0.04"/>
        <geom name="upper_arm_right" class="cloth" type="capsule" fromto="0.08 -0.18 1.40 0.19 -0.24 1.14" size="0.045"/>
        <geom name="forearm_right" class="skin" type="capsule" fromto="0.19 -0.24 1.14 0.335 -0.21 0.92" size="0.035"/>
        <geom name="hand_right" class="skin" type="sphere" pos="0.355 -0.20 0.89" size="0.04"/>
        <geom name="thigh_left" class="trousers" type="capsule" fromto="0.02 0.09 0.88 0.14 0.05 0.48" size="0.07"/>
        <geom name="thigh_right" class="trousers" type="capsule" fromto="-0.03 -0.09 0.88 -0.07 -0.06 0.48" size="0.07"/>

        <!-- either foot can go down (the one on the side of the lean): each shank and foot slides down
             and out along its leg to the ground below walking pace -->
        <!-- the rear (right) shank and foot -->
        <body name="support_leg">
          <inertial pos="-0.09 -0.0476 0.2249" mass="4.275" fullinertia="0.093296 0.098622 0.011134 0.00020596 -0.0040163 0.0039595"/>
          <joint name="foot_down" type="slide" axis="0 -0.819152 -0.573576" range="0 0.32" damping="20"/>
          <geom name="support_shank_collision" class="rider_collision" type="capsule" fromto="-0.07 -0.06 0.48 -0.11 -0.04 0.12" size="0.05"/>
          <geom name="support_foot" class="foot" pos="-0.11 -0.05 0.045"/>
          <!-- the shank reaches up into the thigh, so the extended leg shows no gap at the knee -->
          <geom name="shank_right" class="trousers" type="capsule" fromto="-0.07 -0.06 0.72 -0.11 -0.04 0.08" size="0.05"/>
          <geom name="foot_right" class="visual" type="box" pos="-0.09 -0.04 0.035" size="0.13 0.045 0.035" rgba="0.9 0.9 0.9 1"/>
        </body>
        <!-- the front (left) shank and foot -->
        <body name="support_leg_left">
          <inertial pos="0.1262 0.0438 0.2249" mass="4.275" fullinertia="0.093147 0.098448 0.010838 -5.7697e-05 -0.0020355 -0.0019794"/>
          <joint name="foot_down_left" type="slide" axis="0 0.819152 -0.573576" range="0 0.32" damping="20"/>
          <geom name="support_shank_left_collision" class="rider_collision" type="capsule" fromto="0.14 0.05 0.48 0.11 0.04 0.12" size="0.05"/>
          <geom name="support_foot_left" class="foot" pos="0.11 0.05 0.045"/>
          <geom name="shank_left" class="trousers" type="capsule" fromto="0.14 0.05 0.72 0.11 0.04 0.08" size="0.05"/>
          <geom name="foot_left" class="visual" type="box" pos="0.13 0.04 0.035" size="0.13 0.045 0.035" rgba="0.9 0.9 0.9 1"/>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- MuJoCo skips only parent-child pairs: keep the deck off its grandchild wheel and the rider -->
    <exclude name="deck_front_wheel" body1="deck" body2="front_wheel"/>
    <exclude name="fork_rider" body1="fork" body2="rider"/>
    <exclude name="deck_support_leg" body1="deck" body2="support_leg"/>
    <exclude name="deck_support_leg_left" body1="deck" body2="support_leg_left"/>
  </contact>

  <actuator>
    <!-- hub motor torque [N m]; the 20 km/h limit and the power limit live in its controller -->
    <motor name="rear_motor" joint="rear_wheel" ctrlrange="0 16"/>
    <!-- brakes: torque = kv * ctrl * wheel speed, clamped at the brake's torque limit [N m] -->
    <damper name="front_brake" joint="front_wheel" kv="100" ctrlrange="0 1" forcerange="-30 30"/>
    <damper name="rear_brake" joint="rear_wheel" kv="100" ctrlrange="0 1" forcerange="-12 12"/>
    <!-- the rider's arms on the handlebar: angle [rad] servo, torque-limited -->
    <position name="steer" joint="steer" kp="150" kv="6" ctrlrange="-0.6 0.6" forcerange="-40 40"/>
    <!-- the rider's sideways lean [rad] -->
    <position name="rider_lean" joint="rider_lean" kp="3000" kv="250" ctrlrange="-0.25 0.25" forcerange="-600 600"/>
    <!-- the support legs' extensions [m], right (rear) and left (front) foot -->
    <position name="foot_down" joint="foot_down" kp="60000" kv="6000" ctrlrange="0 0.32" forcerange="-1500 1500"/>
    <position name="foot_down_left" joint="foot_down_left" kp="60000" kv="6000" ctrlrange="0 0.32" forcerange="-1500 1500"/>
  </actuator>

  <keyframe>
    <!-- standing still, right foot down on the ground -->
    <key name="home" qpos="0 0 0.11 1 0 0 0  0  0  0  -0.05  0.27  0" ctrl="0 0 0 0 -0.05 0.27 0"/>
  </keyframe>
</mujoco>
