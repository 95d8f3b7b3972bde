<mujoco model="corridors_network">
  <compiler angle="radian" meshdir="net-city_meshes" />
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
    <mesh name="corridor_12" inertia="shell" file="corridor_12.obj" />
    <mesh name="corridor_13" inertia="shell" file="corridor_13.obj" />
    <mesh name="corridor_14" inertia="shell" file="corridor_14.obj" />
    <mesh name="corridor_15" inertia="shell" file="corridor_15.obj" />
    <mesh name="corridor_16" inertia="shell" file="corridor_16.obj" />
    <mesh name="corridor_17" inertia="shell" file="corridor_17.obj" />
    <mesh name="corridor_18" inertia="shell" file="corridor_18.obj" />
    <mesh name="corridor_19" inertia="shell" file="corridor_19.obj" />
    <mesh name="corridor_20" inertia="shell" file="corridor_20.obj" />
    <mesh name="corridor_21" inertia="shell" file="corridor_21.obj" />
    <mesh name="corridor_22" inertia="shell" file="corridor_22.obj" />
    <mesh name="corridor_23" inertia="shell" file="corridor_23.obj" />
    <mesh name="corridor_24" inertia="shell" file="corridor_24.obj" />
    <mesh name="corridor_25" inertia="shell" file="corridor_25.obj" />
    <mesh name="corridor_26" inertia="shell" file="corridor_26.obj" />
    <mesh name="corridor_27" inertia="shell" file="corridor_27.obj" />
    <mesh name="corridor_28" inertia="shell" file="corridor_28.obj" />
  </asset>
  <worldbody>
    <geom name="floor" size="117 44.5 1" pos="85 0 0" type="plane" contype="0" conaffinity="0" material="grid" />
    <geom name="corridor_0" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_0" />
    <geom name="corridor_1" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_1" />
    <geom name="corridor_2" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_2" />
    <geom name="corridor_3" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_3" />
    <geom name="corridor_4" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_4" />
    <geom name="corridor_5" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_5" />
    <geom name="corridor_6" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_6" />
    <geom name="corridor_7" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_7" />
    <geom name="corridor_8" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_8" />
    <geom name="corridor_9" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_9" />
    <geom name="corridor_10" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_10" />
    <geom name="corridor_11" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_11" />
    <geom name="corridor_12" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_12" />
    <geom name="corridor_13" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_13" />
    <geom name="corridor_14" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_14" />
    <geom name="corridor_15" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_15" />
    <geom name="corridor_16" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_16" />
    <geom name="corridor_17" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_17" />
    <geom name="corridor_18" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_18" />
    <geom name="corridor_19" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_19" />
    <geom name="corridor_20" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_20" />
    <geom name="corridor_21" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_21" />
    <geom name="corridor_22" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_22" />
    <geom name="corridor_23" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_23" />
    <geom name="corridor_24" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_24" />
    <geom name="corridor_25" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_25" />
    <geom name="corridor_26" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_26" />
    <geom name="corridor_27" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.8 0.45 1 0.22" mesh="corridor_27" />
    <geom name="corridor_28" type="mesh" contype="0" conaffinity="0" group="1" rgba="0.25 0.65 1 0.22" mesh="corridor_28" />
    <site name="disc_0" size="2 0.02" pos="0 0 27" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="0.2 0.9 0.3 0.5" />
    <site name="disc_1" size="2 0.02" pos="20 0 27" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_2" size="2 0.02" pos="-15 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="0.2 0.9 0.3 0.5" />
    <site name="disc_3" size="2 0.02" pos="5 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_4" size="2 0.02" pos="12.5 0 19.5" quat="0.707107 0 0 -0.707107" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_5" size="2 0.02" pos="40 0 27" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_6" size="2 0.02" pos="32.5 27.5 27" quat="0.707107 0.707107 0 0" type="cylinder" rgba="0.2 0.9 0.3 0.5" />
    <site name="disc_7" size="2 0.02" pos="32.5 7.5 27" quat="0.707107 0.707107 0 0" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_8" size="2 0.02" pos="60 0 27" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_9" size="2 0.02" pos="67.5 7.5 27" quat="0 0 0.707107 0.707107" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_10" size="2 0.02" pos="75 15 27" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_11" size="2 0.02" pos="95 15 27" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_12" size="2 0.02" pos="102.5 7.5 27" quat="0.707107 0.707107 0 0" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_13" size="2 0.02" pos="110 0 27" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_14" size="2 0.02" pos="67.5 -7.5 27" quat="0.707107 0.707107 0 0" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_15" size="2 0.02" pos="75 -15 27" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_16" size="2 0.02" pos="95 -15 27" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_17" size="2 0.02" pos="102.5 -7.5 27" quat="0 0 0.707107 0.707107" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_18" size="2 0.02" pos="130 0 27" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_19" size="2 0.02" pos="95 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="0.2 0.9 0.3 0.5" />
    <site name="disc_20" size="2 0.02" pos="115 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_21" size="2 0.02" pos="122.5 0 19.5" quat="0.707107 0 0 -0.707107" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_22" size="2 0.02" pos="150 0 27" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_23" size="2 0.02" pos="170 0 27" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 0.8 0.1 0.6" />
    <site name="disc_24" size="2 0.02" pos="157.5 0 19.5" quat="0 0.707107 0.707107 0" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_25" size="2 0.02" pos="165 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_26" size="2 0.02" pos="185 0 12" quat="0.5 0.5 0.5 0.5" type="cylinder" rgba="1 0.8 0.1 0.6" />
    <site name="disc_27" size="2 0.02" pos="157.5 -7.5 27" quat="0.707107 0.707107 0 0" type="cylinder" rgba="1 1 1 0.15" />
    <site name="disc_28" size="2 0.02" pos="157.5 -27.5 27" quat="0.707107 0.707107 0 0" type="cylinder" rgba="1 0.8 0.1 0.6" />
    <camera name="overview" quat="0.856787 0.446015 -0.119509 -0.229575" pos="-11.9815 -167.977 155.314" />
    <light name="sun" castshadow="false" pos="85 0 59" dir="0.282216 0.188144 -0.940721" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1" type="directional" />
    <light name="fill" castshadow="false" pos="85 0 59" dir="-0.455842 0.569803 -0.683763" diffuse="0.2 0.2 0.22" specular="0 0 0" type="directional" />
    <body name="swarm" pos="0 0 27" mocap="true">
      <camera name="tracking" quat="0.856787 0.446015 -0.119509 -0.229575" pos="-5.73406 -9.93169 8.03007" />
    </body>
    <body name="uav_0" pos="0.05 0 27">
      <joint name="uav_0" type="free" />
      <geom name="uav_0" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_1" pos="-14.95 0 12">
      <joint name="uav_1" type="free" />
      <geom name="uav_1" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_2" pos="32.5 27.45 27">
      <joint name="uav_2" type="free" />
      <geom name="uav_2" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_3" pos="95.05 0 12">
      <joint name="uav_3" type="free" />
      <geom name="uav_3" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_4" pos="0.05 -0.3 26.4804">
      <joint name="uav_4" type="free" />
      <geom name="uav_4" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_5" pos="-14.95 -0.3 11.4804">
      <joint name="uav_5" type="free" />
      <geom name="uav_5" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_6" pos="32.2 27.45 26.4804">
      <joint name="uav_6" type="free" />
      <geom name="uav_6" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_7" pos="95.05 -0.3 11.4804">
      <joint name="uav_7" type="free" />
      <geom name="uav_7" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_8" pos="0.05 0.3 26.4804">
      <joint name="uav_8" type="free" />
      <geom name="uav_8" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_9" pos="-14.95 0.3 11.4804">
      <joint name="uav_9" type="free" />
      <geom name="uav_9" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_10" pos="32.8 27.45 26.4804">
      <joint name="uav_10" type="free" />
      <geom name="uav_10" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_11" pos="95.05 0.3 11.4804">
      <joint name="uav_11" type="free" />
      <geom name="uav_11" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_12" pos="0.05 -0.6 27">
      <joint name="uav_12" type="free" />
      <geom name="uav_12" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_13" pos="-14.95 -0.6 12">
      <joint name="uav_13" type="free" />
      <geom name="uav_13" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_14" pos="31.9 27.45 27">
      <joint name="uav_14" type="free" />
      <geom name="uav_14" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_15" pos="95.05 -0.6 12">
      <joint name="uav_15" type="free" />
      <geom name="uav_15" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_16" pos="0.05 0.6 27">
      <joint name="uav_16" type="free" />
      <geom name="uav_16" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_17" pos="-14.95 0.6 12">
      <joint name="uav_17" type="free" />
      <geom name="uav_17" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_18" pos="33.1 27.45 27">
      <joint name="uav_18" type="free" />
      <geom name="uav_18" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_19" pos="95.05 0.6 12">
      <joint name="uav_19" type="free" />
      <geom name="uav_19" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_20" pos="0.05 -0.3 27.5196">
      <joint name="uav_20" type="free" />
      <geom name="uav_20" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_21" pos="-14.95 -0.3 12.5196">
      <joint name="uav_21" type="free" />
      <geom name="uav_21" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_22" pos="32.2 27.45 27.5196">
      <joint name="uav_22" type="free" />
      <geom name="uav_22" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_23" pos="95.05 -0.3 12.5196">
      <joint name="uav_23" type="free" />
      <geom name="uav_23" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_24" pos="0.05 0.3 27.5196">
      <joint name="uav_24" type="free" />
      <geom name="uav_24" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_25" pos="-14.95 0.3 12.5196">
      <joint name="uav_25" type="free" />
      <geom name="uav_25" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_26" pos="32.8 27.45 27.5196">
      <joint name="uav_26" type="free" />
      <geom name="uav_26" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_27" pos="95.05 0.3 12.5196">
      <joint name="uav_27" type="free" />
      <geom name="uav_27" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_28" pos="0.05 0 25.9608">
      <joint name="uav_28" type="free" />
      <geom name="uav_28" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_29" pos="-14.95 0 10.9608">
      <joint name="uav_29" type="free" />
      <geom name="uav_29" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_30" pos="32.5 27.45 25.9608">
      <joint name="uav_30" type="free" />
      <geom name="uav_30" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_31" pos="95.05 0 10.9608">
      <joint name="uav_31" type="free" />
      <geom name="uav_31" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_32" pos="0.05 -0.9 26.4804">
      <joint name="uav_32" type="free" />
      <geom name="uav_32" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_33" pos="-14.95 -0.9 11.4804">
      <joint name="uav_33" type="free" />
      <geom name="uav_33" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_34" pos="31.6 27.45 26.4804">
      <joint name="uav_34" type="free" />
      <geom name="uav_34" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_35" pos="95.05 -0.9 11.4804">
      <joint name="uav_35" type="free" />
      <geom name="uav_35" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_36" pos="0.05 0.9 26.4804">
      <joint name="uav_36" type="free" />
      <geom name="uav_36" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_37" pos="-14.95 0.9 11.4804">
      <joint name="uav_37" type="free" />
      <geom name="uav_37" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_38" pos="33.4 27.45 26.4804">
      <joint name="uav_38" type="free" />
      <geom name="uav_38" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="uav_39" pos="95.05 0.9 11.4804">
      <joint name="uav_39" type="free" />
      <geom name="uav_39" size="0.2" contype="0" conaffinity="0" rgba="1 0.85 0.1 1" material="uav" />
    </body>
    <body name="obstacle_0" pos="98.9531 13.1451 28.4939" mocap="true">
      <geom name="obstacle_0" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_1" pos="18.1448 0.558932 25.816" mocap="true">
      <geom name="obstacle_1" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_2" pos="123.299 -1.81475 19.0174" mocap="true">
      <geom name="obstacle_2" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_3" pos="63.359 0.740702 26.3013" mocap="true">
      <geom name="obstacle_3" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_4" pos="12.0932 0.767413 17.7275" mocap="true">
      <geom name="obstacle_4" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_5" pos="128.422 1.60654 26.68" mocap="true">
      <geom name="obstacle_5" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_6" pos="76.4282 -13.7557 26.7663" mocap="true">
      <geom name="obstacle_6" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_7" pos="-13.2061 0.423985 11.0103" mocap="true">
      <geom name="obstacle_7" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_8" pos="125.283 0.900323 25.4524" mocap="true">
      <geom name="obstacle_8" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_9" pos="162.719 0.644596 11.2842" mocap="true">
      <geom name="obstacle_9" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_10" pos="97.9541 -1.48882 10.9153" mocap="true">
      <geom name="obstacle_10" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_11" pos="108.394 1.70168 26.9778" mocap="true">
      <geom name="obstacle_11" size="0.2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" material="uav" />
    </body>
    <body name="obstacle_12" pos="115.132 -17.266 3.43407" mocap="true">
      <geom name="obstacle_12" size="0.2" contype="0" conaffinity="0" rgba="0.85 0.05 0.05 1" material="uav" />
    </body>
    <body name="obstacle_13" pos="170.386 -20.5598 6.35941" mocap="true">
      <geom name="obstacle_13" size="0.2" contype="0" conaffinity="0" rgba="0.85 0.05 0.05 1" material="uav" />
    </body>
    <body name="obstacle_14" pos="193.686 21.0893 18.9937" mocap="true">
      <geom name="obstacle_14" size="0.2" contype="0" conaffinity="0" rgba="0.85 0.05 0.05 1" material="uav" />
    </body>
    <body name="obstacle_15" pos="89.3633 -5.49591 3.42161" mocap="true">
      <geom name="obstacle_15" size="0.2" contype="0" conaffinity="0" rgba="0.85 0.05 0.05 1" material="uav" />
    </body>
    <body name="obstacle_16" pos="-22.3377 -1.27437 8.39493" mocap="true">
      <geom name="obstacle_16" size="0.2" contype="0" conaffinity="0" rgba="0.85 0.05 0.05 1" material="uav" />
    </body>
    <body name="obstacle_17" pos="35.2209 32.852 2.88315" mocap="true">
      <geom name="obstacle_17" size="0.2" contype="0" conaffinity="0" rgba="0.85 0.05 0.05 1" material="uav" />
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
    <numeric name="corridor_0_anchor" data="10.0 0.0 27.0" />
    <numeric name="corridor_0_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_0_radius" data="2.0" />
    <numeric name="corridor_0_length" data="20.0" />
    <numeric name="corridor_0_entry_disc" data="0" />
    <numeric name="corridor_0_exit_disc" data="1" />
    <text name="corridor_1_type" data="cylinder" />
    <numeric name="corridor_1_anchor" data="-5.0 0.0 12.0" />
    <numeric name="corridor_1_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_1_radius" data="2.0" />
    <numeric name="corridor_1_length" data="20.0" />
    <numeric name="corridor_1_entry_disc" data="2" />
    <numeric name="corridor_1_exit_disc" data="3" />
    <text name="corridor_2_type" data="torus" />
    <numeric name="corridor_2_anchor" data="5.0 0.0 19.5" />
    <numeric name="corridor_2_axis" data="0.0 -1.0 0.0" />
    <numeric name="corridor_2_begin" data="5.0 0.0 12.0" />
    <numeric name="corridor_2_end" data="12.5 0.0 19.5" />
    <numeric name="corridor_2_radius" data="2.0" />
    <numeric name="corridor_2_entry_disc" data="3" />
    <numeric name="corridor_2_exit_disc" data="4" />
    <text name="corridor_3_type" data="torus" />
    <numeric name="corridor_3_anchor" data="20.0 0.0 19.5" />
    <numeric name="corridor_3_axis" data="0.0 1.0 0.0" />
    <numeric name="corridor_3_begin" data="12.5 0.0 19.5" />
    <numeric name="corridor_3_end" data="20.0 0.0 27.0" />
    <numeric name="corridor_3_radius" data="2.0" />
    <numeric name="corridor_3_entry_disc" data="4" />
    <numeric name="corridor_3_exit_disc" data="1" />
    <text name="corridor_4_type" data="cylinder" />
    <numeric name="corridor_4_anchor" data="30.0 0.0 27.0" />
    <numeric name="corridor_4_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_4_radius" data="2.0" />
    <numeric name="corridor_4_length" data="20.0" />
    <numeric name="corridor_4_entry_disc" data="1" />
    <numeric name="corridor_4_exit_disc" data="5" />
    <text name="corridor_5_type" data="cylinder" />
    <numeric name="corridor_5_anchor" data="32.5 17.5 27.0" />
    <numeric name="corridor_5_direction" data="0.0 -1.0 0.0" />
    <numeric name="corridor_5_radius" data="2.0" />
    <numeric name="corridor_5_length" data="20.0" />
    <numeric name="corridor_5_entry_disc" data="6" />
    <numeric name="corridor_5_exit_disc" data="7" />
    <text name="corridor_6_type" data="torus" />
    <numeric name="corridor_6_anchor" data="40.0 7.5 27.0" />
    <numeric name="corridor_6_axis" data="0.0 0.0 1.0" />
    <numeric name="corridor_6_begin" data="32.5 7.5 27.0" />
    <numeric name="corridor_6_end" data="40.0 0.0 27.0" />
    <numeric name="corridor_6_radius" data="2.0" />
    <numeric name="corridor_6_entry_disc" data="7" />
    <numeric name="corridor_6_exit_disc" data="5" />
    <text name="corridor_7_type" data="cylinder" />
    <numeric name="corridor_7_anchor" data="50.0 0.0 27.0" />
    <numeric name="corridor_7_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_7_radius" data="2.0" />
    <numeric name="corridor_7_length" data="20.0" />
    <numeric name="corridor_7_entry_disc" data="5" />
    <numeric name="corridor_7_exit_disc" data="8" />
    <text name="corridor_8_type" data="torus" />
    <numeric name="corridor_8_anchor" data="60.0 7.5 27.0" />
    <numeric name="corridor_8_axis" data="0.0 0.0 1.0" />
    <numeric name="corridor_8_begin" data="60.0 0.0 27.0" />
    <numeric name="corridor_8_end" data="67.5 7.5 27.0" />
    <numeric name="corridor_8_radius" data="2.0" />
    <numeric name="corridor_8_entry_disc" data="8" />
    <numeric name="corridor_8_exit_disc" data="9" />
    <text name="corridor_9_type" data="torus" />
    <numeric name="corridor_9_anchor" data="75.0 7.5 27.0" />
    <numeric name="corridor_9_axis" data="0.0 0.0 -1.0" />
    <numeric name="corridor_9_begin" data="67.5 7.5 27.0" />
    <numeric name="corridor_9_end" data="75.0 15.0 27.0" />
    <numeric name="corridor_9_radius" data="2.0" />
    <numeric name="corridor_9_entry_disc" data="9" />
    <numeric name="corridor_9_exit_disc" data="10" />
    <text name="corridor_10_type" data="cylinder" />
    <numeric name="corridor_10_anchor" data="85.0 15.0 27.0" />
    <numeric name="corridor_10_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_10_radius" data="2.0" />
    <numeric name="corridor_10_length" data="20.0" />
    <numeric name="corridor_10_entry_disc" data="10" />
    <numeric name="corridor_10_exit_disc" data="11" />
    <text name="corridor_11_type" data="torus" />
    <numeric name="corridor_11_anchor" data="95.0 7.5 27.0" />
    <numeric name="corridor_11_axis" data="0.0 0.0 -1.0" />
    <numeric name="corridor_11_begin" data="95.0 15.0 27.0" />
    <numeric name="corridor_11_end" data="102.5 7.5 27.0" />
    <numeric name="corridor_11_radius" data="2.0" />
    <numeric name="corridor_11_entry_disc" data="11" />
    <numeric name="corridor_11_exit_disc" data="12" />
    <text name="corridor_12_type" data="torus" />
    <numeric name="corridor_12_anchor" data="110.0 7.5 27.0" />
    <numeric name="corridor_12_axis" data="0.0 0.0 1.0" />
    <numeric name="corridor_12_begin" data="102.5 7.5 27.0" />
    <numeric name="corridor_12_end" data="110.0 0.0 27.0" />
    <numeric name="corridor_12_radius" data="2.0" />
    <numeric name="corridor_12_entry_disc" data="12" />
    <numeric name="corridor_12_exit_disc" data="13" />
    <text name="corridor_13_type" data="torus" />
    <numeric name="corridor_13_anchor" data="60.0 -7.5 27.0" />
    <numeric name="corridor_13_axis" data="0.0 0.0 -1.0" />
    <numeric name="corridor_13_begin" data="60.0 0.0 27.0" />
    <numeric name="corridor_13_end" data="67.5 -7.5 27.0" />
    <numeric name="corridor_13_radius" data="2.0" />
    <numeric name="corridor_13_entry_disc" data="8" />
    <numeric name="corridor_13_exit_disc" data="14" />
    <text name="corridor_14_type" data="torus" />
    <numeric name="corridor_14_anchor" data="75.0 -7.5 27.0" />
    <numeric name="corridor_14_axis" data="0.0 0.0 1.0" />
    <numeric name="corridor_14_begin" data="67.5 -7.5 27.0" />
    <numeric name="corridor_14_end" data="75.0 -15.0 27.0" />
    <numeric name="corridor_14_radius" data="2.0" />
    <numeric name="corridor_14_entry_disc" data="14" />
    <numeric name="corridor_14_exit_disc" data="15" />
    <text name="corridor_15_type" data="cylinder" />
    <numeric name="corridor_15_anchor" data="85.0 -15.0 27.0" />
    <numeric name="corridor_15_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_15_radius" data="2.0" />
    <numeric name="corridor_15_length" data="20.0" />
    <numeric name="corridor_15_entry_disc" data="15" />
    <numeric name="corridor_15_exit_disc" data="16" />
    <text name="corridor_16_type" data="torus" />
    <numeric name="corridor_16_anchor" data="95.0 -7.5 27.0" />
    <numeric name="corridor_16_axis" data="0.0 0.0 1.0" />
    <numeric name="corridor_16_begin" data="95.0 -15.0 27.0" />
    <numeric name="corridor_16_end" data="102.5 -7.5 27.0" />
    <numeric name="corridor_16_radius" data="2.0" />
    <numeric name="corridor_16_entry_disc" data="16" />
    <numeric name="corridor_16_exit_disc" data="17" />
    <text name="corridor_17_type" data="torus" />
    <numeric name="corridor_17_anchor" data="110.0 -7.5 27.0" />
    <numeric name="corridor_17_axis" data="0.0 0.0 -1.0" />
    <numeric name="corridor_17_begin" data="102.5 -7.5 27.0" />
    <numeric name="corridor_17_end" data="110.0 0.0 27.0" />
    <numeric name="corridor_17_radius" data="2.0" />
    <numeric name="corridor_17_entry_disc" data="17" />
    <numeric name="corridor_17_exit_disc" data="13" />
    <text name="corridor_18_type" data="cylinder" />
    <numeric name="corridor_18_anchor" data="120.0 0.0 27.0" />
    <numeric name="corridor_18_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_18_radius" data="2.0" />
    <numeric name="corridor_18_length" data="20.0" />
    <numeric name="corridor_18_entry_disc" data="13" />
    <numeric name="corridor_18_exit_disc" data="18" />
    <text name="corridor_19_type" data="cylinder" />
    <numeric name="corridor_19_anchor" data="105.0 0.0 12.0" />
    <numeric name="corridor_19_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_19_radius" data="2.0" />
    <numeric name="corridor_19_length" data="20.0" />
    <numeric name="corridor_19_entry_disc" data="19" />
    <numeric name="corridor_19_exit_disc" data="20" />
    <text name="corridor_20_type" data="torus" />
    <numeric name="corridor_20_anchor" data="115.0 0.0 19.5" />
    <numeric name="corridor_20_axis" data="0.0 -1.0 0.0" />
    <numeric name="corridor_20_begin" data="115.0 0.0 12.0" />
    <numeric name="corridor_20_end" data="122.5 0.0 19.5" />
    <numeric name="corridor_20_radius" data="2.0" />
    <numeric name="corridor_20_entry_disc" data="20" />
    <numeric name="corridor_20_exit_disc" data="21" />
    <text name="corridor_21_type" data="torus" />
    <numeric name="corridor_21_anchor" data="130.0 0.0 19.5" />
    <numeric name="corridor_21_axis" data="0.0 1.0 0.0" />
    <numeric name="corridor_21_begin" data="122.5 0.0 19.5" />
    <numeric name="corridor_21_end" data="130.0 0.0 27.0" />
    <numeric name="corridor_21_radius" data="2.0" />
    <numeric name="corridor_21_entry_disc" data="21" />
    <numeric name="corridor_21_exit_disc" data="18" />
    <text name="corridor_22_type" data="cylinder" />
    <numeric name="corridor_22_anchor" data="140.0 0.0 27.0" />
    <numeric name="corridor_22_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_22_radius" data="2.0" />
    <numeric name="corridor_22_length" data="20.0" />
    <numeric name="corridor_22_entry_disc" data="18" />
    <numeric name="corridor_22_exit_disc" data="22" />
    <text name="corridor_23_type" data="cylinder" />
    <numeric name="corridor_23_anchor" data="160.0 0.0 27.0" />
    <numeric name="corridor_23_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_23_radius" data="2.0" />
    <numeric name="corridor_23_length" data="20.0" />
    <numeric name="corridor_23_entry_disc" data="22" />
    <numeric name="corridor_23_exit_disc" data="23" />
    <text name="corridor_24_type" data="torus" />
    <numeric name="corridor_24_anchor" data="150.0 0.0 19.5" />
    <numeric name="corridor_24_axis" data="0.0 1.0 0.0" />
    <numeric name="corridor_24_begin" data="150.0 0.0 27.0" />
    <numeric name="corridor_24_end" data="157.5 0.0 19.5" />
    <numeric name="corridor_24_radius" data="2.0" />
    <numeric name="corridor_24_entry_disc" data="22" />
    <numeric name="corridor_24_exit_disc" data="24" />
    <text name="corridor_25_type" data="torus" />
    <numeric name="corridor_25_anchor" data="165.0 0.0 19.5" />
    <numeric name="corridor_25_axis" data="0.0 -1.0 0.0" />
    <numeric name="corridor_25_begin" data="157.5 0.0 19.5" />
    <numeric name="corridor_25_end" data="165.0 0.0 12.0" />
    <numeric name="corridor_25_radius" data="2.0" />
    <numeric name="corridor_25_entry_disc" data="24" />
    <numeric name="corridor_25_exit_disc" data="25" />
    <text name="corridor_26_type" data="cylinder" />
    <numeric name="corridor_26_anchor" data="175.0 0.0 12.0" />
    <numeric name="corridor_26_direction" data="1.0 0.0 0.0" />
    <numeric name="corridor_26_radius" data="2.0" />
    <numeric name="corridor_26_length" data="20.0" />
    <numeric name="corridor_26_entry_disc" data="25" />
    <numeric name="corridor_26_exit_disc" data="26" />
    <text name="corridor_27_type" data="torus" />
    <numeric name="corridor_27_anchor" data="150.0 -7.5 27.0" />
    <numeric name="corridor_27_axis" data="0.0 0.0 -1.0" />
    <numeric name="corridor_27_begin" data="150.0 0.0 27.0" />
    <numeric name="corridor_27_end" data="157.5 -7.5 27.0" />
    <numeric name="corridor_27_radius" data="2.0" />
    <numeric name="corridor_27_entry_disc" data="22" />
    <numeric name="corridor_27_exit_disc" data="27" />
    <text name="corridor_28_type" data="cylinder" />
    <numeric name="corridor_28_anchor" data="157.5 -17.5 27.0" />
    <numeric name="corridor_28_direction" data="0.0 -1.0 0.0" />
    <numeric name="corridor_28_radius" data="2.0" />
    <numeric name="corridor_28_length" data="20.0" />
    <numeric name="corridor_28_entry_disc" data="27" />
    <numeric name="corridor_28_exit_disc" data="28" />
    <numeric name="network_origins" data="0 2 6 19" />
    <numeric name="network_destinations" data="23 26 28" />
    <numeric name="network_path_0" data="0 4 7 8 9 10 11 12 18 22 23" />
    <numeric name="network_path_1" data="0 4 7 8 9 10 11 12 18 22 24 25 26" />
    <numeric name="network_path_2" data="0 4 7 8 9 10 11 12 18 22 27 28" />
    <numeric name="network_path_3" data="0 4 7 13 14 15 16 17 18 22 23" />
    <numeric name="network_path_4" data="0 4 7 13 14 15 16 17 18 22 24 25 26" />
    <numeric name="network_path_5" data="0 4 7 13 14 15 16 17 18 22 27 28" />
    <numeric name="network_path_6" data="1 2 3 4 7 8 9 10 11 12 18 22 23" />
    <numeric name="network_path_7" data="1 2 3 4 7 8 9 10 11 12 18 22 24 25 26" />
    <numeric name="network_path_8" data="1 2 3 4 7 8 9 10 11 12 18 22 27 28" />
    <numeric name="network_path_9" data="1 2 3 4 7 13 14 15 16 17 18 22 23" />
    <numeric name="network_path_10" data="1 2 3 4 7 13 14 15 16 17 18 22 24 25 26" />
    <numeric name="network_path_11" data="1 2 3 4 7 13 14 15 16 17 18 22 27 28" />
    <numeric name="network_path_12" data="5 6 7 8 9 10 11 12 18 22 23" />
    <numeric name="network_path_13" data="5 6 7 8 9 10 11 12 18 22 24 25 26" />
    <numeric name="network_path_14" data="5 6 7 8 9 10 11 12 18 22 27 28" />
    <numeric name="network_path_15" data="5 6 7 13 14 15 16 17 18 22 23" />
    <numeric name="network_path_16" data="5 6 7 13 14 15 16 17 18 22 24 25 26" />
    <numeric name="network_path_17" data="5 6 7 13 14 15 16 17 18 22 27 28" />
    <numeric name="network_path_18" data="19 20 21 22 23" />
    <numeric name="network_path_19" data="19 20 21 22 24 25 26" />
    <numeric name="network_path_20" data="19 20 21 22 27 28" />
    <!--
    Obstacles: obstacle_j_home = where static obstacle j sits in every episode (inside a
    corridor, at least obstacles_clearance from the first entry disc centre; add or remove
    obstacle_j_home numerics to change how many, numbered from 0). obstacles_<field> = the
    ObstacleConfig settings: mobile (how many mobile obstacles; every episode draws their
    starts, waypoints and speeds, the bodies here show one start), radius, clearance,
    jitter, speed_min, speed_max, margin. Run regen after editing, to move the bodies.
  -->
    <numeric name="obstacles_mobile" data="6" />
    <numeric name="obstacles_radius" data="0.0" />
    <numeric name="obstacles_clearance" data="3.0" />
    <numeric name="obstacles_jitter" data="0.003" />
    <numeric name="obstacles_speed_min" data="0.5" />
    <numeric name="obstacles_speed_max" data="2.0" />
    <numeric name="obstacles_margin" data="10.0" />
    <numeric name="obstacle_0_home" data="98.95314733427877 13.145065440249908 28.49388266180142" />
    <numeric name="obstacle_1_home" data="18.144810960669368 0.5589318651368632 25.815960407731787" />
    <numeric name="obstacle_2_home" data="123.2992894780054 -1.814746668726558 19.017356266966353" />
    <numeric name="obstacle_3_home" data="63.35903206298599 0.7407015237972807 26.301326417063763" />
    <numeric name="obstacle_4_home" data="12.093166185570746 0.7674130390449898 17.727527984190544" />
    <numeric name="obstacle_5_home" data="128.4220098385551 1.6065378861139756 26.679976985322273" />
    <numeric name="obstacle_6_home" data="76.42817194106965 -13.755672862789073 26.76627142526701" />
    <numeric name="obstacle_7_home" data="-13.206135555672269 0.42398479758826735 11.010251804407714" />
    <numeric name="obstacle_8_home" data="125.28319398567734 0.9003234071044275 25.452359466767767" />
    <numeric name="obstacle_9_home" data="162.71940996544114 0.6445962438474632 11.284155345796643" />
    <numeric name="obstacle_10_home" data="97.95410931217303 -1.4888165525560775 10.915252779461616" />
    <numeric name="obstacle_11_home" data="108.39398312793622 1.7016845654120285 26.9778227669777" />
  </custom>
</mujoco>
