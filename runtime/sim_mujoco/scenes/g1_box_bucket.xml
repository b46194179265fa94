<!-- KINO-RT scene: the pick-and-place task — floor, light, a box, a bucket, a target marker, and a G1.
     The robot is not part of this project: the loader points the `robot` model asset below at the user's G1
     MJCF (kino_sim_mujoco::SceneSpec::with_robot). Loaded as is, MuJoCo looks for `robot.xml` beside this file.
     Box: 0.471 x 0.459 x 0.408 m, the box of the holosoma pick-carry-place clip (shared/motions/, README);
     its 2.0 kg mass is this project's choice (the clip records no mass). Bucket: open container 0.5 x 0.5 m,
     0.35 m high, 1.5 kg, made of a bottom and four 1 cm walls. Both stand off the robot's walking lanes
     (+x, +y, turning in place) so the walking checks run unobstructed.
     Grasping by contact: elliptic friction cones with impratio 10 (MuJoCo's documented setting for grasping:
     it makes friction hard instead of soft and slipping), and torsional friction on the box (condim 4, 0.03 m:
     a squeezed rubber palm's contact patch). Measured with the whole-body controller: with pyramidal cones and
     impratio 1 the box, held 0.13 m behind its centre of mass, slowly rotates out of the palms during the lift;
     with these settings it stays held. No equality constraint anywhere: the box is held by friction alone. -->
<mujoco model="kino_g1_box_bucket">
  <option timestep="0.002" cone="elliptic" impratio="10"/>
  <statistic center="1.0 0.0 0.8" extent="2.5"/>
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
    <material name="cardboard" rgba="0.72 0.52 0.30 1"/>
    <!-- The box's AprilTags (tag36h11 ids 0-3 on its +x, -x, +y, -y faces, 4 on top, 5 underneath; kino_perception renders these
         files and its registry says where each sits, runtime/perception/src/registry.rs). -->
    <texture type="2d" name="tag0" file="tags/tag36h11_0.png"/>
    <texture type="2d" name="tag1" file="tags/tag36h11_1.png"/>
    <texture type="2d" name="tag2" file="tags/tag36h11_2.png"/>
    <texture type="2d" name="tag3" file="tags/tag36h11_3.png"/>
    <texture type="2d" name="tag4" file="tags/tag36h11_4.png"/>
    <texture type="2d" name="tag5" file="tags/tag36h11_5.png"/>
    <material name="tag0" texture="tag0"/>
    <material name="tag1" texture="tag1"/>
    <material name="tag2" texture="tag2"/>
    <material name="tag3" texture="tag3"/>
    <material name="tag4" texture="tag4"/>
    <material name="tag5" texture="tag5"/>
    <material name="bucket" rgba="0.15 0.35 0.8 1"/>
  </asset>
  <worldbody>
    <light pos="1 0 3.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" friction="1 0.005 0.0001" material="groundplane"/>
    <attach model="robot" body="pelvis" prefix="g1/"/>
    <body name="box" pos="1.0 -1.2 0.204">
      <freejoint name="box_joint"/>
      <geom name="box_geom" type="box" size="0.2355 0.2295 0.204" mass="2.0" condim="4" friction="1 0.03 0.0001" material="cardboard"/>
      <!-- Tag sheets: 0.25 m printed images 1 mm off the faces, seen only (no contact, no mass). MuJoCo maps a 2D
           texture mirrored onto a box's -x and +y faces: the sheets on the -x and +y faces are turned half a turn
           so that their +x and -y faces, which show the image as printed, face out; the sheet underneath is turned
           half a turn about x so that its +z face does. -->
      <geom name="tag0" type="box" pos="0.2365 0 0" size="0.001 0.125 0.125" material="tag0" contype="0" conaffinity="0" mass="0"/>
      <geom name="tag1" type="box" pos="-0.2365 0 0" euler="0 0 180" size="0.001 0.125 0.125" material="tag1" contype="0" conaffinity="0" mass="0"/>
      <geom name="tag2" type="box" pos="0 0.2305 0" euler="0 0 180" size="0.125 0.001 0.125" material="tag2" contype="0" conaffinity="0" mass="0"/>
      <geom name="tag3" type="box" pos="0 -0.2305 0" size="0.125 0.001 0.125" material="tag3" contype="0" conaffinity="0" mass="0"/>
      <geom name="tag4" type="box" pos="0 0 0.205" size="0.125 0.125 0.001" material="tag4" contype="0" conaffinity="0" mass="0"/>
      <geom name="tag5" type="box" pos="0 0 -0.205" euler="180 0 0" size="0.125 0.125 0.001" material="tag5" contype="0" conaffinity="0" mass="0"/>
    </body>
    <body name="bucket" pos="-1.2 1.2 0">
      <freejoint name="bucket_joint"/>
      <geom name="bucket_bottom" type="box" pos="0 0 0.005" size="0.25 0.25 0.005" mass="0.5" material="bucket"/>
      <geom name="bucket_wall_px" type="box" pos="0.245 0 0.175" size="0.005 0.25 0.175" mass="0.25" material="bucket"/>
      <geom name="bucket_wall_nx" type="box" pos="-0.245 0 0.175" size="0.005 0.25 0.175" mass="0.25" material="bucket"/>
      <geom name="bucket_wall_py" type="box" pos="0 0.245 0.175" size="0.24 0.005 0.175" mass="0.25" material="bucket"/>
      <geom name="bucket_wall_ny" type="box" pos="0 -0.245 0.175" size="0.24 0.005 0.175" mass="0.25" material="bucket"/>
    </body>
    <body name="target_marker" mocap="true" pos="3 0 0">
      <geom name="target_disc" type="cylinder" size="0.3 0.002" rgba="0.1 0.9 0.2 0.5" contype="0" conaffinity="0"/>
      <geom name="target_heading" type="box" pos="0.2 0 0.004" size="0.1 0.02 0.002" rgba="0.1 0.6 0.1 0.8"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
