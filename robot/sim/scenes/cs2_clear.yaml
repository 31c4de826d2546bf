# CS2 (i) of the paper: a black and a blue cable on a horizontal plane.
name: cs2_clear
description: A black and a blue cable on a horizontal plane, no occlusion.
seed: 201
plane:
  center: [0.42, 0.0, 0.10]
  rpy_deg: [0.0, 0.0, 90.0]
  size: [0.40, 0.30]
  color: [196, 178, 150]
cables:
  - name: black
    radius: 0.003
    color: [22, 22, 24]
    control_points:
      - [-0.16, -0.06]
      - [-0.08, -0.09]
      - [0.00, -0.05]
      - [0.08, -0.08]
      - [0.16, -0.04]
  - name: blue
    radius: 0.0035
    color: [30, 70, 170]
    control_points:
      - [-0.15, 0.10]
      - [-0.07, 0.04]
      - [0.01, 0.07]
      - [0.08, 0.03]
      - [0.15, 0.08]
camera:
  position: [0.42, 0.0, 0.52]
  look_at: [0.42, 0.0, 0.10]
  up_hint: [1.0, 0.0, 0.0]
