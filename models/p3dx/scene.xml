<!-- The P3-DX in the servoing workspace: floor, light, overview camera and three textured square
patterns (the boards of epivs_mj.patterns; a test checks that they match).

World frame: the target camera C3 sits at the origin (X = Y = 0) at camera height (0.40 m),
looking along +X. Paper frame: z = X, x = -Y, y (down) = 0.40 - Z. -->
<mujoco model="p3dx scene">
  <include file="p3dx.xml"/>

  <statistic center="0 0 0.5" extent="5"/>

  <visual>
    <global offwidth="1280" offheight="960" azimuth="160" elevation="-25"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.55 0.55 0.55" diffuse="0.3 0.3 0.3" specular="0 0 0"/>
    <map znear="0.005" zfar="60"/>
    <rgba haze="0.55 0.6 0.65 1"/>
  </visual>

  <default>
    <default class="scene">
      <default class="board_frame">
        <geom rgba="0.5 0.5 0.5 1" friction="1 0.005 0.0001"/>
      </default>
      <default class="pattern">
        <geom contype="0" conaffinity="0" group="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="floor" rgba="0.62 0.62 0.6 1" specular="0" shininess="0" reflectance="0"/>
    <texture name="board_centre" type="2d" file="board_centre.png"/>
    <texture name="board_left" type="2d" file="board_left.png"/>
    <texture name="board_right" type="2d" file="board_right.png"/>
    <material name="board_centre" texture="board_centre" texrepeat="1 1" texuniform="false"
              specular="0" shininess="0" reflectance="0"/>
    <material name="board_left" texture="board_left" texrepeat="1 1" texuniform="false"
              specular="0" shininess="0" reflectance="0"/>
    <material name="board_right" texture="board_right" texrepeat="1 1" texuniform="false"
              specular="0" shininess="0" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="sun" directional="true" castshadow="false" pos="0 0 6" dir="0.4 0.25 -1"
           diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <geom name="floor" type="plane" size="12 12 0.1" material="floor" friction="1 0.005 0.0001"/>
    <camera name="overview" pos="-7.5 -4.5 5.0"
            xyaxes="0.5046 -0.8634 0 0.4025 0.2352 0.8847" fovy="50"/>

    <!-- Boards: a grey frame standing on the floor and, 1 mm in front of it, the pattern area
         (a finite plane whose texture spans it exactly once). Local x = board u (rightward as
         seen from the front), local y = up, local z = front normal. -->
    <geom name="board_centre" class="board_frame" type="box" pos="3.211 0 0.855"
          xyaxes="0 -1 0 0 0 1" size="1.61 0.855 0.01"/>
    <geom name="pattern_centre" class="pattern" type="plane" pos="3.2 0 0.88"
          xyaxes="0 -1 0 0 0 1" size="1.56 0.78 0.1" material="board_centre"/>
    <geom name="board_left" class="board_frame" type="box" pos="1.96681 2.83875 0.855"
          xyaxes="0.707107 -0.707107 0 0 0 1" size="1.805 0.855 0.01"/>
    <geom name="pattern_left" class="pattern" type="plane" pos="1.95903 2.83097 0.88"
          xyaxes="0.707107 -0.707107 0 0 0 1" size="1.755 0.78 0.1" material="board_left"/>
    <geom name="board_right" class="board_frame" type="box" pos="1.96681 -2.83875 0.855"
          xyaxes="-0.707107 -0.707107 0 0 0 1" size="1.805 0.855 0.01"/>
    <geom name="pattern_right" class="pattern" type="plane" pos="1.95903 -2.83097 0.88"
          xyaxes="-0.707107 -0.707107 0 0 0 1" size="1.755 0.78 0.1" material="board_right"/>
  </worldbody>
</mujoco>
