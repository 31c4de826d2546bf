# A ChArUco board (OpenCV aruco) printed on a level support, for `cabletouch calibrate hand-eye`.
name: calibration_board
description: A 8 x 6 ChArUco board (25 mm squares) on a level support, a ball-ended pin (6 mm, 12 mm tall) beside it; one cable off to the side.
seed: 7
plane:
  center: [0.42, 0.0, 0.1]
  rpy_deg: [0.0, 0.0, 90.0]
  size: [0.4, 0.3]
  color: [196, 178, 150]
board:
  squares_x: 8
  squares_y: 6
  square_m: 0.025
  marker_m: 0.018
  dictionary: DICT_5X5_100
  center: [-0.03, 0.0]
  yaw_deg: 0.0
peg:   # cabletouch calibrate pad-mount presses its top
  center: [0.10, 0.10]
  radius: 0.003
  height: 0.012
cables:
- name: cable0
  radius: 0.004
  color: [30, 30, 32]
  control_points:
  - [0.13, -0.12]
  - [0.15, 0.0]
  - [0.14, 0.12]
camera:
  position: [0.42, 0.0, 0.5]
  look_at: [0.42, 0.0, 0.1]
  up_hint: [1.0, 0.0, 0.0]
