<mujoco model="corridors_cttc">
  <compiler angle="radian" meshdir="cttc_meshes" />
  <visual>
    <global offwidth="1280" offheight="720" />
    <headlight ambient="0.2 0.2 0.2" diffuse="0.3 0.3 0.3" />
    <map zfar="200" />
  </visual>
  <asset>
    <texture type="skybox" colorspace="auto" name="sky" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.1 0.12 0.2" width="512" height="3072" />
    <texture type="2d" colorspace="auto" name="grid" builtin="checker" mark="edge" rgb1="0.22 0.25 0.28" rgb2="0.26 0.29 0.32" markrgb="0.6 0.6 0.6" width="300" height="300" />
    <material name="grid" texture="grid" texrepeat="0.25 0.25" texuniform="true" />
    <material name="uav" specular="0.1" shininess="0.2" />
    <mesh name="corridor_0" inertia="shell" file="corridor_0.obj" />
    <mesh name="corridor_1" inertia="shell" file="corridor_1.obj" />
    <mesh name="corridor_2" inertia="shell" file="corridor_2.obj" />
    <mesh name="corridor_3" inertia="shell" file="corridor_3.obj" />
  </asset>
  <worldbody>
    <geom name="floor" size="40.0524 21.2422 1" pos="23.0524 4.24215 -11.3798" type="plane" contype="0" conaffinity="0" material="grid" />
    <geom name="corridor_0" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_0" />
    <geom name="corridor_1" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_1" />
    <geom name="corridor_2" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_2" />
    <geom name="corridor_3" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_3" />
    <site name="disc_0" size="2 0.02" pos="0 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="0.2 0.9 0.3 0.5" />
    <site name="disc_1" size="2 0.02" pos="20 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_2" size="2 0.02" pos="26.3489 5.41868 8.69139" quat="0 0 0.872103 0.489322" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_3" size="2 0.02" pos="30.4286 8.17652 3.22037" quat="0.402913 0.726963 0.486341 0.269551" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_4" size="2 0.02" pos="46.1049 1.70415 -7.37975" quat="0.402913 0.726963 0.486341 0.269551" type="cylinder" rgba="1 0.8 0.1 0.6" />
    <camera name="overview" quat="0.856787 0.446015 -0.119509 -0.229575" pos="-2.73078 -40.4157 38.4173" />
    <light name="sun" castshadow="false" pos="23.0524 4.24215 44" dir="0.282216 0.188144 -0.940721" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1" type="directional" />
    <light name="fill" castshadow="false" pos="23.0524 4.24215 44" dir="-0.455842 0.569803 -0.683763" diffuse="0.2 0.2 0.22" specular="0 0 0" type="directional" />
    <body name="swarm" pos="0 0 12" mocap="true">
      <camera name="tracking" quat="0.856787 0.446015 -0.119509 -0.229575" pos="-5.73406 -9.93169 8.03007" />
    </body>
    <body name="uav_0" pos="0.05 0 12">
      <joint name="uav_0" type="free" />
      <geom name="uav_0" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_1" pos="0.05 -0.3 11.4804">
      <joint name="uav_1" type="free" />
      <geom name="uav_1" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_2" pos="0.05 0.3 11.4804">
      <joint name="uav_2" type="free" />
      <geom name="uav_2" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_3" pos="0.05 -0.6 12">
      <joint name="uav_3" type="free" />
      <geom name="uav_3" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_4" pos="0.05 0.6 12">
      <joint name="uav_4" type="free" />
      <geom name="uav_4" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
  </worldbody>
  <custom>
    <!--
    Corridor parameters: the source of truth of this scene. After editing them run
      python -m mjcorridor.scene regen THIS_FILE
    to rebuild the meshes, discs and cameras (loading refuses stale meshes).
    cylinder: anchor = centre, direction = flow axis, radius, length.
    torus: anchor = centre of the ring, axis = its normal (the flow turns about it by the
      right-hand rule), begin / end = centres of the entry / exit discs
      (|begin - anchor| = |end - anchor| = R > radius), radius = tube radius.
    Consecutive corridors must share their disc exactly (corridor k's exit = k+1's entry).
    uavs_body: how the UAVs are drawn, point (spheres) or quadrotor (arms and rotors);
      regen keeps it (edit it and regen to switch).
  -->
    <text name="uavs_body" data="point" />
    <text name="corridor_0_type" data="cylinder" />
    <numeric name="corridor_0_anchor" data="10.0 0.0 12.0" />
    <numeric name="corridor_0_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_0_radius" data="2.0" />
    <numeric name="corridor_0_length" data="20.0" />
    <text name="corridor_1_type" data="torus" />
    <numeric name="corridor_1_anchor" data="20.0 5.418675844501786 8.691388576231098" />
    <numeric name="corridor_1_axis" data="0.0 0.5211286884490384 0.8534781134132176" />
    <numeric name="corridor_1_begin" data="20.0 0.0 12.0" />
    <numeric name="corridor_1_end" data="26.34893356881935 5.418675844501786 8.691388576231098" />
    <numeric name="corridor_1_radius" data="2.0" />
    <text name="corridor_2_type" data="torus" />
    <numeric name="corridor_2_anchor" data="30.42858169367846 3.7342835948530526 5.932776449624621" />
    <numeric name="corridor_2_axis" data="-0.6209956589724378 -0.4084679634506667 -0.6689680966771528" />
    <numeric name="corridor_2_begin" data="26.34893356881935 5.418675844501786 8.691388576231098" />
    <numeric name="corridor_2_end" data="30.42858169367846 8.176524191463914 3.220370613429407" />
    <numeric name="corridor_2_radius" data="2.0" />
    <text name="corridor_3_type" data="cylinder" />
    <numeric name="corridor_3_anchor" data="38.266721725199886 4.940337658535386 -2.079691421146534" />
    <numeric name="corridor_3_direction" data="0.7838140031521431 -0.32361865329285283 -0.5300062034575941" />
    <numeric name="corridor_3_radius" data="2.0" />
    <numeric name="corridor_3_length" data="20.0" />
  </custom>
</mujoco>
