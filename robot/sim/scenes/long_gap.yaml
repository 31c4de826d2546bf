# Stress scene: 15 cm of one cable hidden under a cloth sheet.
name: long_gap
description: One 0.40 m cable with 15 cm of it under a see-through sheet.
seed: 301
plane:
  center: [0.42, 0.0, 0.10]
  rpy_deg: [0.0, 0.0, 90.0]
  size: [0.40, 0.30]
cables:
  - name: cable0
    radius: 0.0035
    color: [170, 40, 35]
    control_points:
      - [-0.17, 0.02]
      - [-0.09, -0.03]
      - [0.00, 0.01]
      - [0.09, -0.02]
      - [0.17, 0.03]
occluders:
  - name: cloth
    kind: sheet
    center: [0.0, 0.0]
    size: [0.137, 0.12, 0.001]
    color: [90, 130, 90]
camera:
  position: [0.42, 0.0, 0.52]
  look_at: [0.42, 0.0, 0.10]
  up_hint: [1.0, 0.0, 0.0]
