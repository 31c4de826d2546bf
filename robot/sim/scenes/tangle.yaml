# Stress scene: three cables with several shallow crossings.
name: tangle
description: Three cables crossing each other at shallow angles.
seed: 401
plane:
  center: [0.42, 0.0, 0.10]
  rpy_deg: [0.0, 0.0, 90.0]
  size: [0.40, 0.30]
cables:
  - name: black
    radius: 0.003
    color: [22, 22, 24]
    control_points:
      - [-0.17, -0.05]
      - [-0.08, -0.01]
      - [0.00, -0.02]
      - [0.08, 0.01]
      - [0.17, 0.00]
  - name: blue
    radius: 0.0035
    color: [30, 70, 170]
    control_points:
      - [-0.17, 0.03]
      - [-0.08, -0.03]
      - [0.00, 0.01]
      - [0.08, -0.03]
      - [0.17, -0.06]
  - name: red
    radius: 0.0025
    color: [175, 35, 30]
    control_points:
      - [-0.16, -0.10]
      - [-0.06, -0.04]
      - [0.02, 0.03]
      - [0.10, 0.00]
      - [0.16, 0.07]
camera:
  position: [0.42, 0.0, 0.52]
  look_at: [0.42, 0.0, 0.10]
  up_hint: [1.0, 0.0, 0.0]
