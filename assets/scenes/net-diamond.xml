<mujoco model="corridors_network">
  <compiler angle="radian" meshdir="net-diamond_meshes" />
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
    <mesh name="corridor_7" inertia="shell" file="corridor_7.obj" />
    <mesh name="corridor_8" inertia="shell" file="corridor_8.obj" />
    <mesh name="corridor_9" inertia="shell" file="corridor_9.obj" />
    <mesh name="corridor_10" inertia="shell" file="corridor_10.obj" />
    <mesh name="corridor_11" inertia="shell" file="corridor_11.obj" />
  </asset>
  <worldbody>
    <geom name="floor" size="62 32 1" pos="25 0 0" type="plane" contype="0" conaffinity="0" material="grid" />
    <geom name="corridor_0" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_0" />
    <geom name="corridor_1" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_1" />
    <geom name="corridor_2" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_2" />
    <geom name="corridor_3" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_3" />
    <geom name="corridor_4" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_4" />
    <geom name="corridor_5" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_5" />
    <geom name="corridor_6" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_6" />
    <geom name="corridor_7" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_7" />
    <geom name="corridor_8" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_8" />
    <geom name="corridor_9" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_9" />
    <geom name="corridor_10" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_10" />
    <geom name="corridor_11" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_11" />
    <site name="disc_0" size="2 0.02" pos="-20 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="0.2 0.9 0.3 0.5" />
    <site name="disc_1" size="2 0.02" pos="0 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_2" size="2 0.02" pos="7.5 7.5 12" quat="0 0 0.707107 0.707107" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_3" size="2 0.02" pos="15 15 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_4" size="2 0.02" pos="35 15 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_5" size="2 0.02" pos="42.5 7.5 12" quat="0.707107 0.707107 0 0" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_6" size="2 0.02" pos="7.5 -7.5 12" quat="0.707107 0.707107 0 0" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_7" size="2 0.02" pos="15 -15 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_8" size="2 0.02" pos="35 -15 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_9" size="2 0.02" pos="42.5 -7.5 12" quat="0 0 0.707107 0.707107" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_10" size="2 0.02" pos="50 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_11" size="2 0.02" pos="70 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 0.8 0.1 0.6" />
    <camera name="overview" quat="0.856787 0.446015 -0.119509 -0.229575" pos="-20.5048 -78.8167 75.7256" />
    <light name="sun" castshadow="false" pos="25 0 44" dir="0.282216 0.188144 -0.940721" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1" type="directional" />
    <light name="fill" castshadow="false" pos="25 0 44" dir="-0.455842 0.569803 -0.683763" diffuse="0.2 0.2 0.22" specular="0 0 0" type="directional" />
    <body name="swarm" pos="-20 0 12" mocap="true">
      <camera name="tracking" quat="0.856787 0.446015 -0.119509 -0.229575" pos="-5.73406 -9.93169 8.03007" />
    </body>
    <body name="uav_0" pos="-19.95 0 12">
      <joint name="uav_0" type="free" />
      <geom name="uav_0" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_1" pos="-19.95 -0.3 11.4804">
      <joint name="uav_1" type="free" />
      <geom name="uav_1" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_2" pos="-19.95 0.3 11.4804">
      <joint name="uav_2" type="free" />
      <geom name="uav_2" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_3" pos="-19.95 -0.6 12">
      <joint name="uav_3" type="free" />
      <geom name="uav_3" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_4" pos="-19.95 0.6 12">
      <joint name="uav_4" type="free" />
      <geom name="uav_4" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_5" pos="-19.95 -0.3 12.5196">
      <joint name="uav_5" type="free" />
      <geom name="uav_5" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_6" pos="-19.95 0.3 12.5196">
      <joint name="uav_6" type="free" />
      <geom name="uav_6" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_7" pos="-19.95 0 10.9608">
      <joint name="uav_7" type="free" />
      <geom name="uav_7" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_8" pos="-19.95 -0.9 11.4804">
      <joint name="uav_8" type="free" />
      <geom name="uav_8" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_9" pos="-19.95 0.9 11.4804">
      <joint name="uav_9" type="free" />
      <geom name="uav_9" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_10" pos="-19.95 -0.9 12.5196">
      <joint name="uav_10" type="free" />
      <geom name="uav_10" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_11" pos="-19.95 0.9 12.5196">
      <joint name="uav_11" type="free" />
      <geom name="uav_11" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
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
    A corridor network: corridor_k_entry_disc / _exit_disc say which discs each joins (below).
    uavs_body: how the UAVs are drawn, point (spheres) or quadrotor (arms and rotors);
      regen keeps it (edit it and regen to switch).
  -->
    <!--
    Network graph: corridor_k_entry_disc / corridor_k_exit_disc = the discs corridor k
    flows from and to (numbered 0.. without gaps). All corridors at one disc must meet
    there as consecutive corridors of a route do (same centre, normal and radius).
    network_origins / network_destinations = the disc numbers where UAVs start / arrive.
    network_path_q (q = 0, 1, ... without gaps) = one path UAVs fly: corridor numbers in
    flight order from an origin to a destination, each corridor starting at the disc the
    one before it ends at; every origin needs a path, every destination a path to it.
    Run regen after editing.
  -->
    <text name="uavs_body" data="point" />
    <text name="corridor_0_type" data="cylinder" />
    <numeric name="corridor_0_anchor" data="-10.0 0.0 12.0" />
    <numeric name="corridor_0_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_0_radius" data="2.0" />
    <numeric name="corridor_0_length" data="20.0" />
    <numeric name="corridor_0_entry_disc" data="0" />
    <numeric name="corridor_0_exit_disc" data="1" />
    <text name="corridor_1_type" data="torus" />
    <numeric name="corridor_1_anchor" data="0.0 7.5 12.0" />
    <numeric name="corridor_1_axis" data="0.0 0.0 1.0" />
    <numeric name="corridor_1_begin" data="0.0 0.0 12.0" />
    <numeric name="corridor_1_end" data="7.5 7.5 12.0" />
    <numeric name="corridor_1_radius" data="2.0" />
    <numeric name="corridor_1_entry_disc" data="1" />
    <numeric name="corridor_1_exit_disc" data="2" />
    <text name="corridor_2_type" data="torus" />
    <numeric name="corridor_2_anchor" data="15.0 7.5 12.0" />
    <numeric name="corridor_2_axis" data="0.0 0.0 -1.0" />
    <numeric name="corridor_2_begin" data="7.5 7.5 12.0" />
    <numeric name="corridor_2_end" data="15.0 15.0 12.0" />
    <numeric name="corridor_2_radius" data="2.0" />
    <numeric name="corridor_2_entry_disc" data="2" />
    <numeric name="corridor_2_exit_disc" data="3" />
    <text name="corridor_3_type" data="cylinder" />
    <numeric name="corridor_3_anchor" data="25.0 15.0 12.0" />
    <numeric name="corridor_3_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_3_radius" data="2.0" />
    <numeric name="corridor_3_length" data="20.0" />
    <numeric name="corridor_3_entry_disc" data="3" />
    <numeric name="corridor_3_exit_disc" data="4" />
    <text name="corridor_4_type" data="torus" />
    <numeric name="corridor_4_anchor" data="35.0 7.5 12.0" />
    <numeric name="corridor_4_axis" data="0.0 0.0 -1.0" />
    <numeric name="corridor_4_begin" data="35.0 15.0 12.0" />
    <numeric name="corridor_4_end" data="42.5 7.5 12.0" />
    <numeric name="corridor_4_radius" data="2.0" />
    <numeric name="corridor_4_entry_disc" data="4" />
    <numeric name="corridor_4_exit_disc" data="5" />
    <text name="corridor_5_type" data="torus" />
    <numeric name="corridor_5_anchor" data="50.0 7.5 12.0" />
    <numeric name="corridor_5_axis" data="0.0 0.0 1.0" />
    <numeric name="corridor_5_begin" data="42.5 7.5 12.0" />
    <numeric name="corridor_5_end" data="50.0 0.0 12.0" />
    <numeric name="corridor_5_radius" data="2.0" />
    <numeric name="corridor_5_entry_disc" data="5" />
    <numeric name="corridor_5_exit_disc" data="10" />
    <text name="corridor_6_type" data="torus" />
    <numeric name="corridor_6_anchor" data="0.0 -7.5 12.0" />
    <numeric name="corridor_6_axis" data="0.0 0.0 -1.0" />
    <numeric name="corridor_6_begin" data="0.0 0.0 12.0" />
    <numeric name="corridor_6_end" data="7.5 -7.5 12.0" />
    <numeric name="corridor_6_radius" data="2.0" />
    <numeric name="corridor_6_entry_disc" data="1" />
    <numeric name="corridor_6_exit_disc" data="6" />
    <text name="corridor_7_type" data="torus" />
    <numeric name="corridor_7_anchor" data="15.0 -7.5 12.0" />
    <numeric name="corridor_7_axis" data="0.0 0.0 1.0" />
    <numeric name="corridor_7_begin" data="7.5 -7.5 12.0" />
    <numeric name="corridor_7_end" data="15.0 -15.0 12.0" />
    <numeric name="corridor_7_radius" data="2.0" />
    <numeric name="corridor_7_entry_disc" data="6" />
    <numeric name="corridor_7_exit_disc" data="7" />
    <text name="corridor_8_type" data="cylinder" />
    <numeric name="corridor_8_anchor" data="25.0 -15.0 12.0" />
    <numeric name="corridor_8_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_8_radius" data="2.0" />
    <numeric name="corridor_8_length" data="20.0" />
    <numeric name="corridor_8_entry_disc" data="7" />
    <numeric name="corridor_8_exit_disc" data="8" />
    <text name="corridor_9_type" data="torus" />
    <numeric name="corridor_9_anchor" data="35.0 -7.5 12.0" />
    <numeric name="corridor_9_axis" data="0.0 0.0 1.0" />
    <numeric name="corridor_9_begin" data="35.0 -15.0 12.0" />
    <numeric name="corridor_9_end" data="42.5 -7.5 12.0" />
    <numeric name="corridor_9_radius" data="2.0" />
    <numeric name="corridor_9_entry_disc" data="8" />
    <numeric name="corridor_9_exit_disc" data="9" />
    <text name="corridor_10_type" data="torus" />
    <numeric name="corridor_10_anchor" data="50.0 -7.5 12.0" />
    <numeric name="corridor_10_axis" data="0.0 0.0 -1.0" />
    <numeric name="corridor_10_begin" data="42.5 -7.5 12.0" />
    <numeric name="corridor_10_end" data="50.0 0.0 12.0" />
    <numeric name="corridor_10_radius" data="2.0" />
    <numeric name="corridor_10_entry_disc" data="9" />
    <numeric name="corridor_10_exit_disc" data="10" />
    <text name="corridor_11_type" data="cylinder" />
    <numeric name="corridor_11_anchor" data="60.0 0.0 12.0" />
    <numeric name="corridor_11_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_11_radius" data="2.0" />
    <numeric name="corridor_11_length" data="20.0" />
    <numeric name="corridor_11_entry_disc" data="10" />
    <numeric name="corridor_11_exit_disc" data="11" />
    <numeric name="network_origins" data="0" />
    <numeric name="network_destinations" data="11" />
    <numeric name="network_path_0" data="0 1 2 3 4 5 11" />
    <numeric name="network_path_1" data="0 6 7 8 9 10 11" />
  </custom>
</mujoco>
