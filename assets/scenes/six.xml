<mujoco model="corridors_cttctc">
  <compiler angle="radian" meshdir="six_meshes" />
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
    <mesh name="corridor_4" inertia="shell" file="corridor_4.obj" />
    <mesh name="corridor_5" inertia="shell" file="corridor_5.obj" />
  </asset>
  <worldbody>
    <geom name="floor" size="31.9686 29.3255 1" pos="14.9686 12.3255 -15.1654" type="plane" contype="0" conaffinity="0" material="grid" />
    <geom name="corridor_0" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_0" />
    <geom name="corridor_1" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_1" />
    <geom name="corridor_2" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_2" />
    <geom name="corridor_3" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_3" />
    <geom name="corridor_4" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_4" />
    <geom name="corridor_5" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_5" />
    <site name="disc_0" size="2 0.02" pos="0 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="0.2 0.9 0.3 0.5" />
    <site name="disc_1" size="2 0.02" pos="20 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_2" size="2 0.02" pos="29.9372 9.41694 15.1733" quat="0 0 0.583382 0.812198" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_3" size="2 0.02" pos="25.1307 19.2605 11.5269" quat="-0.187117 -0.51403 0.786618 0.286344" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_4" size="2 0.02" pos="13.3556 24.4229 -3.79292" quat="-0.187117 -0.51403 0.786618 0.286344" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_5" size="2 0.02" pos="7.41465 19.8312 -9.45521" quat="0.668055 0.727844 -0.114003 -0.104638" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_6" size="2 0.02" pos="1.32183 0.858759 -11.1654" quat="0.668055 0.727844 -0.114003 -0.104638" type="cylinder" rgba="1 0.8 0.1 0.6" />
    <camera name="overview" quat="0.856787 0.446015 -0.119509 -0.229575" pos="-9.6319 -30.2839 36.7157" />
    <light name="sun" castshadow="false" pos="14.9686 12.3255 47.6949" dir="0.282216 0.188144 -0.940721" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1" type="directional" />
    <light name="fill" castshadow="false" pos="14.9686 12.3255 47.6949" dir="-0.455842 0.569803 -0.683763" diffuse="0.2 0.2 0.22" specular="0 0 0" type="directional" />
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
    <numeric name="corridor_1_anchor" data="20.0 9.4169411757865 15.173272540644575" />
    <numeric name="corridor_1_axis" data="0.0 -0.3193318613912279 0.9476429508524894" />
    <numeric name="corridor_1_begin" data="20.0 0.0 12.0" />
    <numeric name="corridor_1_end" data="29.937224950932332 9.4169411757865 15.173272540644575" />
    <numeric name="corridor_1_radius" data="2.0" />
    <text name="corridor_2_type" data="torus" />
    <numeric name="corridor_2_anchor" data="25.130737591568227 11.524168683453698 8.919905636435825" />
    <numeric name="corridor_2_axis" data="-0.8083097347687946 -0.18800902265324773 0.5579318776328985" />
    <numeric name="corridor_2_begin" data="29.937224950932332 9.4169411757865 15.173272540644575" />
    <numeric name="corridor_2_end" data="25.130737591568227 19.26051854443544 11.52686113508504" />
    <numeric name="corridor_2_radius" data="2.0" />
    <text name="corridor_3_type" data="cylinder" />
    <numeric name="corridor_3_anchor" data="19.243162770999056 21.84170906627913 3.8669709124941054" />
    <numeric name="corridor_3_direction" data="-0.588757482056917 0.258119052184369 -0.7659890222590935" />
    <numeric name="corridor_3_radius" data="2.0" />
    <numeric name="corridor_3_length" data="20.0" />
    <text name="corridor_4_type" data="torus" />
    <numeric name="corridor_4_anchor" data="11.329781346080381 18.114741143802725 -4.361526784236734" />
    <numeric name="corridor_4_axis" data="-0.7487045634448893 0.18300859478061765 0.6371415313046399" />
    <numeric name="corridor_4_begin" data="13.355587950429886 24.422899588122817 -3.7929193100968295" />
    <numeric name="corridor_4_end" data="7.414651669978084 19.831185676522438 -9.455213818391897" />
    <numeric name="corridor_4_radius" data="2.0" />
    <text name="corridor_5_type" data="cylinder" />
    <numeric name="corridor_5_anchor" data="4.368242242491413 10.344972474533636 -10.310286146638852" />
    <numeric name="corridor_5_direction" data="-0.3046409427486671 -0.9486213201988803 -0.08550723282469554" />
    <numeric name="corridor_5_radius" data="2.0" />
    <numeric name="corridor_5_length" data="20.0" />
  </custom>
</mujoco>
