<mujoco model="cmd_prototype_4w_12r">
  <compiler angle="radian" inertiafromgeom="false"/>

  <option impratio="10" cone="elliptic" jacobian="sparse" iterations="50"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>

  <asset>
    <texture type="2d" colorspace="auto" name="grid" builtin="checker" rgb1="0.82 0.82 0.82" rgb2="0.62 0.62 0.62" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.05"/>
  </asset>

  <worldbody>
    <geom name="floor" size="0 0 0.05" type="plane" contype="0" conaffinity="0" solref="0.004" material="grid"/>
    <light name="sun" pos="0 0 3" type="directional"/>
    <body name="pendulum" pos="0 0 0.02975">
      <inertial pos="0 0 0.0853788" mass="2.64" diaginertia="0.0315 0.0534 0.0271"/>
      <joint name="root" type="free"/>
      <geom name="chassis" size="0.115 0.01785 0.0853788" pos="0 0 0.0913288" type="box" contype="0" conaffinity="0" group="1" rgba="0.25 0.45 0.8 1"/>
      <geom name="com_marker" size="0.0033" pos="0 -0.01985 0.0853788" contype="0" conaffinity="0" group="1" rgba="1 0.8 0 1"/>
      <site name="base"/>
      <site name="imu" pos="0 0 0.0853788"/>
      <camera name="side" quat="0.815583 0.57864 0 0" pos="0 -0.75 0.3" mode="trackcom"/>
      <body name="wheel0" pos="-0.105 0 0">
        <inertial pos="0 0 0" mass="0.116" diaginertia="3.29632e-05 9.98604e-05 9.98604e-05"/>
        <joint name="wheel0" damping="2.33e-05" axis="1 0 0"/>
        <geom name="hub0" size="0.0163625 0.0054402" quat="0.707107 0 0.707107 0" type="cylinder" contype="0" conaffinity="0" group="1" rgba="0.3 0.3 0.3 1"/>
        <body name="roller0_0" pos="0 0 -0.0242403" quat="0.92388 0 0 0.382683">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller0_0" damping="0.000101" axis="1 0 0"/>
          <geom name="roller0_0" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller0_1" pos="0 0.0121202 -0.0209927" quat="0.892399 0.239118 -0.0990458 0.369644">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller0_1" damping="0.000101" axis="1 0 0"/>
          <geom name="roller0_1" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller0_2" pos="0 0.0209927 -0.0121202" quat="0.800103 0.46194 -0.191342 0.331414">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller0_2" damping="0.000101" axis="1 0 0"/>
          <geom name="roller0_2" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller0_3" pos="0 0.0242403 0" quat="0.653281 0.653281 -0.270598 0.270598">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller0_3" damping="0.000101" axis="1 0 0"/>
          <geom name="roller0_3" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller0_4" pos="0 0.0209927 0.0121202" quat="0.46194 0.800103 -0.331414 0.191342">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller0_4" damping="0.000101" axis="1 0 0"/>
          <geom name="roller0_4" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller0_5" pos="0 0.0121202 0.0209927" quat="0.239118 0.892399 -0.369644 0.0990458">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller0_5" damping="0.000101" axis="1 0 0"/>
          <geom name="roller0_5" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller0_6" pos="0 0 0.0242403" quat="0 0.92388 -0.382683 0">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller0_6" damping="0.000101" axis="1 0 0"/>
          <geom name="roller0_6" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller0_7" pos="0 -0.0121202 0.0209927" quat="-0.239118 0.892399 -0.369644 -0.0990458">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller0_7" damping="0.000101" axis="1 0 0"/>
          <geom name="roller0_7" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller0_8" pos="0 -0.0209927 0.0121202" quat="-0.46194 0.800103 -0.331414 -0.191342">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller0_8" damping="0.000101" axis="1 0 0"/>
          <geom name="roller0_8" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller0_9" pos="0 -0.0242403 0" quat="0.653281 -0.653281 0.270598 0.270598">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller0_9" damping="0.000101" axis="1 0 0"/>
          <geom name="roller0_9" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller0_10" pos="0 -0.0209927 -0.0121202" quat="0.800103 -0.46194 0.191342 0.331414">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller0_10" damping="0.000101" axis="1 0 0"/>
          <geom name="roller0_10" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller0_11" pos="0 -0.0121202 -0.0209927" quat="0.892399 -0.239118 0.0990458 0.369644">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller0_11" damping="0.000101" axis="1 0 0"/>
          <geom name="roller0_11" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
      </body>
      <body name="wheel1" pos="-0.063 0 0">
        <inertial pos="0 0 0" mass="0.116" diaginertia="3.29632e-05 9.98604e-05 9.98604e-05"/>
        <joint name="wheel1" damping="2.33e-05" axis="1 0 0"/>
        <geom name="hub1" size="0.0163625 0.0054402" quat="0.707107 0 0.707107 0" type="cylinder" contype="0" conaffinity="0" group="1" rgba="0.3 0.3 0.3 1"/>
        <body name="roller1_0" pos="0 0 -0.0242403" quat="0.92388 0 0 -0.382683">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller1_0" damping="0.000101" axis="1 0 0"/>
          <geom name="roller1_0" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller1_1" pos="0 0.0121202 -0.0209927" quat="0.892399 0.239118 0.0990458 -0.369644">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller1_1" damping="0.000101" axis="1 0 0"/>
          <geom name="roller1_1" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller1_2" pos="0 0.0209927 -0.0121202" quat="0.800103 0.46194 0.191342 -0.331414">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller1_2" damping="0.000101" axis="1 0 0"/>
          <geom name="roller1_2" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller1_3" pos="0 0.0242403 0" quat="0.653281 0.653281 0.270598 -0.270598">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller1_3" damping="0.000101" axis="1 0 0"/>
          <geom name="roller1_3" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller1_4" pos="0 0.0209927 0.0121202" quat="0.46194 0.800103 0.331414 -0.191342">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller1_4" damping="0.000101" axis="1 0 0"/>
          <geom name="roller1_4" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller1_5" pos="0 0.0121202 0.0209927" quat="0.239118 0.892399 0.369644 -0.0990458">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller1_5" damping="0.000101" axis="1 0 0"/>
          <geom name="roller1_5" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller1_6" pos="0 0 0.0242403" quat="0 0.92388 0.382683 0">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller1_6" damping="0.000101" axis="1 0 0"/>
          <geom name="roller1_6" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller1_7" pos="0 -0.0121202 0.0209927" quat="-0.239118 0.892399 0.369644 0.0990458">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller1_7" damping="0.000101" axis="1 0 0"/>
          <geom name="roller1_7" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller1_8" pos="0 -0.0209927 0.0121202" quat="-0.46194 0.800103 0.331414 0.191342">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller1_8" damping="0.000101" axis="1 0 0"/>
          <geom name="roller1_8" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller1_9" pos="0 -0.0242403 0" quat="0.653281 -0.653281 -0.270598 -0.270598">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller1_9" damping="0.000101" axis="1 0 0"/>
          <geom name="roller1_9" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller1_10" pos="0 -0.0209927 -0.0121202" quat="0.800103 -0.46194 -0.191342 -0.331414">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller1_10" damping="0.000101" axis="1 0 0"/>
          <geom name="roller1_10" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller1_11" pos="0 -0.0121202 -0.0209927" quat="0.892399 -0.239118 -0.0990458 -0.369644">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller1_11" damping="0.000101" axis="1 0 0"/>
          <geom name="roller1_11" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
      </body>
      <body name="wheel2" pos="0.063 0 0">
        <inertial pos="0 0 0" mass="0.116" diaginertia="3.29632e-05 9.98604e-05 9.98604e-05"/>
        <joint name="wheel2" damping="2.33e-05" axis="1 0 0"/>
        <geom name="hub2" size="0.0163625 0.0054402" quat="0.707107 0 0.707107 0" type="cylinder" contype="0" conaffinity="0" group="1" rgba="0.3 0.3 0.3 1"/>
        <body name="roller2_0" pos="0 0 -0.0242403" quat="0.92388 0 0 0.382683">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller2_0" damping="0.000101" axis="1 0 0"/>
          <geom name="roller2_0" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller2_1" pos="0 0.0121202 -0.0209927" quat="0.892399 0.239118 -0.0990458 0.369644">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller2_1" damping="0.000101" axis="1 0 0"/>
          <geom name="roller2_1" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller2_2" pos="0 0.0209927 -0.0121202" quat="0.800103 0.46194 -0.191342 0.331414">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller2_2" damping="0.000101" axis="1 0 0"/>
          <geom name="roller2_2" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller2_3" pos="0 0.0242403 0" quat="0.653281 0.653281 -0.270598 0.270598">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller2_3" damping="0.000101" axis="1 0 0"/>
          <geom name="roller2_3" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller2_4" pos="0 0.0209927 0.0121202" quat="0.46194 0.800103 -0.331414 0.191342">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller2_4" damping="0.000101" axis="1 0 0"/>
          <geom name="roller2_4" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller2_5" pos="0 0.0121202 0.0209927" quat="0.239118 0.892399 -0.369644 0.0990458">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller2_5" damping="0.000101" axis="1 0 0"/>
          <geom name="roller2_5" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller2_6" pos="0 0 0.0242403" quat="0 0.92388 -0.382683 0">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller2_6" damping="0.000101" axis="1 0 0"/>
          <geom name="roller2_6" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller2_7" pos="0 -0.0121202 0.0209927" quat="-0.239118 0.892399 -0.369644 -0.0990458">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller2_7" damping="0.000101" axis="1 0 0"/>
          <geom name="roller2_7" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller2_8" pos="0 -0.0209927 0.0121202" quat="-0.46194 0.800103 -0.331414 -0.191342">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller2_8" damping="0.000101" axis="1 0 0"/>
          <geom name="roller2_8" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller2_9" pos="0 -0.0242403 0" quat="0.653281 -0.653281 0.270598 0.270598">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller2_9" damping="0.000101" axis="1 0 0"/>
          <geom name="roller2_9" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller2_10" pos="0 -0.0209927 -0.0121202" quat="0.800103 -0.46194 0.191342 0.331414">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller2_10" damping="0.000101" axis="1 0 0"/>
          <geom name="roller2_10" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller2_11" pos="0 -0.0121202 -0.0209927" quat="0.892399 -0.239118 0.0990458 0.369644">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller2_11" damping="0.000101" axis="1 0 0"/>
          <geom name="roller2_11" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
      </body>
      <body name="wheel3" pos="0.105 0 0">
        <inertial pos="0 0 0" mass="0.116" diaginertia="3.29632e-05 9.98604e-05 9.98604e-05"/>
        <joint name="wheel3" damping="2.33e-05" axis="1 0 0"/>
        <geom name="hub3" size="0.0163625 0.0054402" quat="0.707107 0 0.707107 0" type="cylinder" contype="0" conaffinity="0" group="1" rgba="0.3 0.3 0.3 1"/>
        <body name="roller3_0" pos="0 0 -0.0242403" quat="0.92388 0 0 -0.382683">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller3_0" damping="0.000101" axis="1 0 0"/>
          <geom name="roller3_0" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller3_1" pos="0 0.0121202 -0.0209927" quat="0.892399 0.239118 0.0990458 -0.369644">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller3_1" damping="0.000101" axis="1 0 0"/>
          <geom name="roller3_1" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller3_2" pos="0 0.0209927 -0.0121202" quat="0.800103 0.46194 0.191342 -0.331414">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller3_2" damping="0.000101" axis="1 0 0"/>
          <geom name="roller3_2" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller3_3" pos="0 0.0242403 0" quat="0.653281 0.653281 0.270598 -0.270598">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller3_3" damping="0.000101" axis="1 0 0"/>
          <geom name="roller3_3" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller3_4" pos="0 0.0209927 0.0121202" quat="0.46194 0.800103 0.331414 -0.191342">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller3_4" damping="0.000101" axis="1 0 0"/>
          <geom name="roller3_4" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller3_5" pos="0 0.0121202 0.0209927" quat="0.239118 0.892399 0.369644 -0.0990458">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller3_5" damping="0.000101" axis="1 0 0"/>
          <geom name="roller3_5" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller3_6" pos="0 0 0.0242403" quat="0 0.92388 0.382683 0">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller3_6" damping="0.000101" axis="1 0 0"/>
          <geom name="roller3_6" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller3_7" pos="0 -0.0121202 0.0209927" quat="-0.239118 0.892399 0.369644 0.0990458">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller3_7" damping="0.000101" axis="1 0 0"/>
          <geom name="roller3_7" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller3_8" pos="0 -0.0209927 0.0121202" quat="-0.46194 0.800103 0.331414 0.191342">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller3_8" damping="0.000101" axis="1 0 0"/>
          <geom name="roller3_8" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller3_9" pos="0 -0.0242403 0" quat="0.653281 -0.653281 -0.270598 -0.270598">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller3_9" damping="0.000101" axis="1 0 0"/>
          <geom name="roller3_9" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
        <body name="roller3_10" pos="0 -0.0209927 -0.0121202" quat="0.800103 -0.46194 -0.191342 -0.331414">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller3_10" damping="0.000101" axis="1 0 0"/>
          <geom name="roller3_10" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.85 0.2 0.2 1"/>
        </body>
        <body name="roller3_11" pos="0 -0.0121202 -0.0209927" quat="0.892399 -0.239118 -0.0990458 -0.369644">
          <inertial pos="0 0 0" mass="0.00241667" diaginertia="2.92417e-08 1.70198e-07 1.70198e-07"/>
          <joint name="roller3_11" damping="0.000101" axis="1 0 0"/>
          <geom name="roller3_11" size="0.0179411 0.0055 0.0055" type="ellipsoid" contype="0" conaffinity="0" solref="0.004" rgba="0.6 0.2 0.2 1"/>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <pair geom1="floor" geom2="roller0_0" solref="0.004"/>
    <pair geom1="floor" geom2="roller0_1" solref="0.004"/>
    <pair geom1="floor" geom2="roller0_2" solref="0.004"/>
    <pair geom1="floor" geom2="roller0_3" solref="0.004"/>
    <pair geom1="floor" geom2="roller0_4" solref="0.004"/>
    <pair geom1="floor" geom2="roller0_5" solref="0.004"/>
    <pair geom1="floor" geom2="roller0_6" solref="0.004"/>
    <pair geom1="floor" geom2="roller0_7" solref="0.004"/>
    <pair geom1="floor" geom2="roller0_8" solref="0.004"/>
    <pair geom1="floor" geom2="roller0_9" solref="0.004"/>
    <pair geom1="floor" geom2="roller0_10" solref="0.004"/>
    <pair geom1="floor" geom2="roller0_11" solref="0.004"/>
    <pair geom1="floor" geom2="roller1_0" solref="0.004"/>
    <pair geom1="floor" geom2="roller1_1" solref="0.004"/>
    <pair geom1="floor" geom2="roller1_2" solref="0.004"/>
    <pair geom1="floor" geom2="roller1_3" solref="0.004"/>
    <pair geom1="floor" geom2="roller1_4" solref="0.004"/>
    <pair geom1="floor" geom2="roller1_5" solref="0.004"/>
    <pair geom1="floor" geom2="roller1_6" solref="0.004"/>
    <pair geom1="floor" geom2="roller1_7" solref="0.004"/>
    <pair geom1="floor" geom2="roller1_8" solref="0.004"/>
    <pair geom1="floor" geom2="roller1_9" solref="0.004"/>
    <pair geom1="floor" geom2="roller1_10" solref="0.004"/>
    <pair geom1="floor" geom2="roller1_11" solref="0.004"/>
    <pair geom1="floor" geom2="roller2_0" solref="0.004"/>
    <pair geom1="floor" geom2="roller2_1" solref="0.004"/>
    <pair geom1="floor" geom2="roller2_2" solref="0.004"/>
    <pair geom1="floor" geom2="roller2_3" solref="0.004"/>
    <pair geom1="floor" geom2="roller2_4" solref="0.004"/>
    <pair geom1="floor" geom2="roller2_5" solref="0.004"/>
    <pair geom1="floor" geom2="roller2_6" solref="0.004"/>
    <pair geom1="floor" geom2="roller2_7" solref="0.004"/>
    <pair geom1="floor" geom2="roller2_8" solref="0.004"/>
    <pair geom1="floor" geom2="roller2_9" solref="0.004"/>
    <pair geom1="floor" geom2="roller2_10" solref="0.004"/>
    <pair geom1="floor" geom2="roller2_11" solref="0.004"/>
    <pair geom1="floor" geom2="roller3_0" solref="0.004"/>
    <pair geom1="floor" geom2="roller3_1" solref="0.004"/>
    <pair geom1="floor" geom2="roller3_2" solref="0.004"/>
    <pair geom1="floor" geom2="roller3_3" solref="0.004"/>
    <pair geom1="floor" geom2="roller3_4" solref="0.004"/>
    <pair geom1="floor" geom2="roller3_5" solref="0.004"/>
    <pair geom1="floor" geom2="roller3_6" solref="0.004"/>
    <pair geom1="floor" geom2="roller3_7" solref="0.004"/>
    <pair geom1="floor" geom2="roller3_8" solref="0.004"/>
    <pair geom1="floor" geom2="roller3_9" solref="0.004"/>
    <pair geom1="floor" geom2="roller3_10" solref="0.004"/>
    <pair geom1="floor" geom2="roller3_11" solref="0.004"/>
    <pair geom1="floor" geom2="chassis" solref="0.004"/>
  </contact>

  <actuator>
    <general name="motor0" joint="wheel0" ctrlrange="-1 1" ctrllimited="true"/>
    <general name="motor1" joint="wheel1" ctrlrange="-1 1" ctrllimited="true"/>
    <general name="motor2" joint="wheel2" ctrlrange="-1 1" ctrllimited="true"/>
    <general name="motor3" joint="wheel3" ctrlrange="-1 1" ctrllimited="true"/>
  </actuator>

  <sensor>
    <gyro site="imu" name="imu_gyro"/>
    <accelerometer site="imu" name="imu_accel"/>
    <framequat objtype="site" objname="imu" name="imu_quat"/>
    <jointpos joint="wheel0" name="enc_pos0"/>
    <jointvel joint="wheel0" name="enc_vel0"/>
    <jointpos joint="wheel1" name="enc_pos1"/>
    <jointvel joint="wheel1" name="enc_vel1"/>
    <jointpos joint="wheel2" name="enc_pos2"/>
    <jointvel joint="wheel2" name="enc_vel2"/>
    <jointpos joint="wheel3" name="enc_pos3"/>
    <jointvel joint="wheel3" name="enc_vel3"/>
    <framepos objtype="site" objname="base" name="base_pos"/>
    <framequat objtype="site" objname="base" name="base_quat"/>
    <framelinvel objtype="site" objname="base" name="base_linvel"/>
    <frameangvel objtype="site" objname="base" name="base_angvel"/>
  </sensor>
</mujoco>
