<!-- KINO-RT scene: flat floor, light, a target marker, and a G1.
     The robot is not part of this project: the loader points the `robot` model asset below at the user's G1
     MJCF (kino_sim_mujoco::SceneSpec::with_robot, `kino sim walk --robot`). Loaded as is, MuJoCo looks for
     `robot.xml` beside this file (a symlink to a G1 model works).
     Floor friction as in the 29-DoF sim-to-sim study (shared/policies/g1_locomotion/sim2sim_29dof.json). -->
<mujoco model="kino_g1_flat">
  <option timestep="0.002"/>
  <statistic center="1.0 0.0 0.8" extent="2.0"/>
  <visual>
    <!-- fovy: the vertical field of the head camera's D435 colour stream (kino_robot::head_camera); the free cameras
         (third-person and head) share it. -->
    <global offwidth="640" offheight="480" azimuth="135" elevation="-20" fovy="42"/>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <quality shadowsize="0" offsamples="0"/>
  </visual>
  <asset>
    <model name="robot" file="robot.xml"/>
    <texture type="skybox" builtin="gradient" rgb1="0.6 0.75 0.9" rgb2="0.2 0.3 0.4" width="64" height="384"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0"/>
  </asset>
  <worldbody>
    <light pos="1 0 3.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" friction="1 0.005 0.0001" material="groundplane"/>
    <attach model="robot" body="pelvis" prefix="g1/"/>
    <!-- Target marker: a mocap disc, visual only (no collision), moved by the sim to the current goal. -->
    <body name="target_marker" mocap="true" pos="3 0 0">
      <geom name="target_disc" type="cylinder" size="0.3 0.002" rgba="0.1 0.9 0.2 0.5" contype="0" conaffinity="0"/>
      <geom name="target_heading" type="box" pos="0.2 0 0.004" size="0.1 0.02 0.002" rgba="0.1 0.6 0.1 0.8"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
