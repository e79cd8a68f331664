<!-- A minimal room for epivs-mj (scene = "path/to/room.xml"): floor, light and two textured walls.
Leave the robot out: epivs-mj attaches models/p3dx/p3dx.xml at the origin itself.
Frame: the target camera sits at the origin, 0.40 m above the floor, looking along +X (paper
z = X, x = -Y); starts lie behind it (X < 0), facing +X. Texture files are relative to this file. -->
<mujoco model="minimal room">
  <visual>
    <headlight ambient="0.55 0.55 0.55" diffuse="0.3 0.3 0.3" specular="0 0 0"/>
  </visual>

  <asset>
    <texture name="poster" type="2d" file="minimal_room_texture.png"/>
    <material name="poster" texture="poster" texrepeat="1 1" specular="0" shininess="0"/>
    <material name="floor" rgba="0.6 0.6 0.6 1" specular="0" shininess="0"/>
  </asset>

  <worldbody>
    <light name="sun" directional="true" castshadow="false" dir="0.4 0.25 -1"
           diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <geom name="floor" type="plane" size="8 8 2" material="floor"/>
    <!-- Walls: boxes 10 cm thick, 2.5 m tall. A box face shows the whole image; the face toward
         the box's local -y shows it upright (others may be mirrored), so each wall's local -y
         points into the room. -->
    <!-- 4 m ahead of the target, facing it, 6 m wide (local x along world -Y) -->
    <geom name="wall_front" type="box" pos="4 0 1.25" xyaxes="0 -1 0 1 0 0" size="3 0.05 1.25"
          material="poster"/>
    <!-- on the robot's left, along X at Y = 2.5 m, 8 m long -->
    <geom name="wall_left" type="box" pos="0 2.5 1.25" size="4 0.05 1.25" material="poster"/>
  </worldbody>
</mujoco>
