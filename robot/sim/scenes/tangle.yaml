# Stress scene: three cables with several shallow crossings.
name: tangle
description: Three wavy cables with 8 shallow (18-34 deg) crossings.
seed: 401
plane:
  center: [0.42, 0.0, 0.1]
  rpy_deg: [0.0, 0.0, 90.0]
  size: [0.4, 0.3]
cables:
- name: black
  control_points:
  - [-0.17, 0.0049]
  - [-0.1275, -0.0054]
  - [-0.085, -0.0117]
  - [-0.0425, -0.0093]
  - [0.0, 0.0]
  - [0.0425, 0.0093]
  - [0.085, 0.0117]
  - [0.1275, 0.0054]
  - [0.17, -0.0049]
  radius: 0.003
  color: [22, 22, 24]
- name: blue
  control_points:
  - [-0.17, -0.0137]
  - [-0.1275, -0.0063]
  - [-0.085, 0.0057]
  - [-0.0425, 0.0135]
  - [0.0, 0.0113]
  - [0.0425, 0.0007]
  - [0.085, -0.0104]
  - [0.1275, -0.0138]
  - [0.17, -0.007]
  radius: 0.0035
  color: [30, 70, 170]
- name: red
  control_points:
  - [-0.17, -0.0087]
  - [-0.1275, -0.0255]
  - [-0.085, -0.0254]
  - [-0.0425, -0.0085]
  - [0.0, 0.0088]
  - [0.0425, 0.01]
  - [0.085, -0.0063]
  - [0.1275, -0.0241]
  - [0.17, -0.0265]
  radius: 0.0025
  color: [175, 35, 30]
camera:
  position: [0.42, 0.0, 0.52]
  look_at: [0.42, 0.0, 0.1]
  up_hint: [1.0, 0.0, 0.0]
