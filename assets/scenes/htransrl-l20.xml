<mujoco model="corridors_cttcttc">
  <compiler angle="radian" meshdir="htransrl-l20_meshes" />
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
    <mesh name="corridor_6" inertia="shell" file="corridor_6.obj" />
  </asset>
  <worldbody>
    <geom name="floor" size="45.4355 27.5726 1" pos="28.4355 -0.0216249 -31.0007" type="plane" contype="0" conaffinity="0" material="grid" />
    <geom name="corridor_0" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_0" />
    <geom name="corridor_1" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_1" />
    <geom name="corridor_2" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_2" />
    <geom name="corridor_3" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_3" />
    <geom name="corridor_4" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_4" />
    <geom name="corridor_5" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_5" />
    <geom name="corridor_6" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_6" />
    <site name="disc_0" size="2 0.02" pos="0 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="0.2 0.9 0.3 0.5" />
    <site name="disc_1" size="2 0.02" pos="20 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_2" size="2 0.02" pos="26.3489 -6.11192 10.2814" quat="0.603869 0.797084 0 0" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_3" size="2 0.02" pos="31.1267 -10.5635 6.88473" quat="0.369547 0.552572 0.620986 0.415301" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_4" size="2 0.02" pos="49.4854 -8.41576 -0.753665" quat="0.369547 0.552572 0.620986 0.415301" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_5" size="2 0.02" pos="56.8135 1.56839 -4.07211" quat="-0.0391392 -0.0385217 0.700404 0.711631" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_6" size="2 0.02" pos="49.8127 10.536 -11.3866" quat="0.244441 0.696561 -0.63652 -0.223371" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_7" size="2 0.02" pos="37.3653 9.41251 -27.0007" quat="0.244441 0.696561 -0.63652 -0.223371" type="cylinder" rgba="1 0.8 0.1 0.6" />
    <camera name="overview" quat="0.856787 0.446015 -0.119509 -0.229575" pos="-7.34205 -61.9901 42.603" />
    <light name="sun" castshadow="false" pos="28.4355 -0.0216249 44" dir="0.282216 0.188144 -0.940721" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1" type="directional" />
    <light name="fill" castshadow="false" pos="28.4355 -0.0216249 44" dir="-0.455842 0.569803 -0.683763" diffuse="0.2 0.2 0.22" specular="0 0 0" type="directional" />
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
    <body name="uav_5" pos="0.05 -0.3 12.5196">
      <joint name="uav_5" type="free" />
      <geom name="uav_5" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_6" pos="0.05 0.3 12.5196">
      <joint name="uav_6" type="free" />
      <geom name="uav_6" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_7" pos="0.05 0 10.9608">
      <joint name="uav_7" type="free" />
      <geom name="uav_7" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_8" pos="0.05 -0.9 11.4804">
      <joint name="uav_8" type="free" />
      <geom name="uav_8" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_9" pos="0.05 0.9 11.4804">
      <joint name="uav_9" type="free" />
      <geom name="uav_9" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_10" pos="0.05 -0.9 12.5196">
      <joint name="uav_10" type="free" />
      <geom name="uav_10" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_11" pos="0.05 0.9 12.5196">
      <joint name="uav_11" type="free" />
      <geom name="uav_11" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="obstacle_0" pos="42.208 10.1882 -21.8788" mocap="true">
      <geom name="obstacle_0" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_1" pos="25.0952 -3.51128 12.7288" mocap="true">
      <geom name="obstacle_1" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_2" pos="54.7478 -5.43927 -3.58008" mocap="true">
      <geom name="obstacle_2" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_3" pos="58.3328 3.53298 -4.18628" mocap="true">
      <geom name="obstacle_3" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_4" pos="38.9273 -9.47542 -34.5832" mocap="true">
      <geom name="obstacle_4" size="0.2" contype="0" conaffinity="0" rgba="0.85 0.05 0.05 1" material="uav" />
    </body>
    <body name="obstacle_5" pos="22.4636 15.5025 -31.8786" mocap="true">
      <geom name="obstacle_5" size="0.2" contype="0" conaffinity="0" rgba="0.85 0.05 0.05 1" material="uav" />
    </body>
    <body name="obstacle_6" pos="36.3854 0.609333 12.1302" mocap="true">
      <geom name="obstacle_6" size="0.2" contype="0" conaffinity="0" rgba="0.85 0.05 0.05 1" material="uav" />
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
    <numeric name="corridor_1_anchor" data="20.0 -6.111916088296647 10.281442700721957" />
    <numeric name="corridor_1_axis" data="0.0 0.27068440402623795 -0.9626681429324232" />
    <numeric name="corridor_1_begin" data="20.0 0.0 12.0" />
    <numeric name="corridor_1_end" data="26.34893356881935 -6.111916088296647 10.281442700721957" />
    <numeric name="corridor_1_radius" data="2.0" />
    <text name="corridor_2_type" data="torus" />
    <numeric name="corridor_2_anchor" data="31.126665047403357 -5.552972203836351 8.293602015210311" />
    <numeric name="corridor_2_axis" data="0.3967302233794036 -0.2484707570635921 0.8836670259444867" />
    <numeric name="corridor_2_begin" data="26.34893356881935 -6.111916088296647 10.281442700721957" />
    <numeric name="corridor_2_end" data="31.126665047403357 -10.563532449483734 6.884725525541503" />
    <numeric name="corridor_2_radius" data="2.0" />
    <text name="corridor_3_type" data="cylinder" />
    <numeric name="corridor_3_anchor" data="40.306017583706385 -9.489645608737233 3.065530051683344" />
    <numeric name="corridor_3_direction" data="0.9179352536303029 0.10738868407465012 -0.3819195473858159" />
    <numeric name="corridor_3_radius" data="2.0" />
    <numeric name="corridor_3_length" data="20.0" />
    <text name="corridor_4_type" data="torus" />
    <numeric name="corridor_4_anchor" data="48.491216961598084 0.594768364945784 -0.609497834031726" />
    <numeric name="corridor_4_axis" data="0.38127559115735693 0.02728220067344512 0.9240587671322761" />
    <numeric name="corridor_4_begin" data="49.485370120009414 -8.41575876799073 -0.7536654221748149" />
    <numeric name="corridor_4_end" data="56.813540346200995 1.568391889243 -4.072114579249416" />
    <numeric name="corridor_4_radius" data="2.0" />
    <text name="corridor_5_type" data="torus" />
    <numeric name="corridor_5_anchor" data="50.861366497200535 1.0311377376259463 -11.538628619149229" />
    <numeric name="corridor_5_axis" data="-0.7750072850220007 -0.09550346812442279 0.6246941617616055" />
    <numeric name="corridor_5_begin" data="56.813540346200995 1.568391889243 -4.072114579249416" />
    <numeric name="corridor_5_end" data="49.81266897969305 10.536028765528044 -11.386551255101722" />
    <numeric name="corridor_5_radius" data="2.0" />
    <text name="corridor_6_type" data="cylinder" />
    <numeric name="corridor_6_anchor" data="43.58900515174935 9.974269429417065 -19.19362721252889" />
    <numeric name="corridor_6_direction" data="-0.6223663827943698 -0.05617593361109795 -0.780707595742717" />
    <numeric name="corridor_6_radius" data="2.0" />
    <numeric name="corridor_6_length" data="20.0" />
    <!--
    Obstacles: obstacle_j_home = where static obstacle j sits in every episode (inside a
    corridor, at least obstacles_clearance from the first entry disc centre; add or remove
    obstacle_j_home numerics to change how many, numbered from 0). obstacles_<field> = the
    ObstacleConfig settings: mobile (how many mobile obstacles; every episode draws their
    starts, waypoints and speeds, the bodies here show one start), radius, clearance,
    jitter, speed_min, speed_max, margin. Run regen after editing, to move the bodies.
  -->
    <numeric name="obstacles_mobile" data="3" />
    <numeric name="obstacles_radius" data="0.0" />
    <numeric name="obstacles_clearance" data="3.0" />
    <numeric name="obstacles_jitter" data="0.003" />
    <numeric name="obstacles_speed_min" data="0.5" />
    <numeric name="obstacles_speed_max" data="2.0" />
    <numeric name="obstacles_margin" data="10.0" />
    <numeric name="obstacle_0_home" data="42.208021904288174 10.188236959211427 -21.878797076692063" />
    <numeric name="obstacle_1_home" data="25.095152586800033 -3.511275885413692 12.72882086223455" />
    <numeric name="obstacle_2_home" data="54.7477629347665 -5.439266236834532 -3.5800759619269864" />
    <numeric name="obstacle_3_home" data="58.33280042583897 3.532976801536023 -4.186279377755908" />
  </custom>
</mujoco>
