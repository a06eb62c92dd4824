<mujoco model="scooter scene">
  <include file="scooter.xml"/>

  <statistic center="0.4 0 0.8" extent="2.0"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="-140" elevation="-20" offwidth="1280" offheight="720"/>
    <quality offsamples="0"/>
  </visual>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.6 0.75 0.9" rgb2="0.95 0.95 1" width="512" height="3072"/>
    <texture name="paving" type="2d" builtin="checker" mark="edge" rgb1="0.62 0.62 0.6" rgb2="0.58 0.58 0.56" markrgb="0.45 0.45 0.44" width="300" height="300"/>
    <material name="paving" texture="paving" texuniform="true" texrepeat="2 2" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 6" dir="0.2 0.3 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="paving" contype="1" conaffinity="1" friction="0.8 0.005 0.0001"/>
  </worldbody>
</mujoco>
