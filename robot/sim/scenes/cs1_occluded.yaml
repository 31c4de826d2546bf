# CS1 (ii) of the paper: cs1_clear with an occluder over the self-crossing.
name: cs1_occluded
description: 'CS1 (ii): the cable of cs1_clear with a cloth sheet over its self-crossing.'
seed: 102
plane:
  center: [0.42, 0.0, 0.1]
  rpy_deg: [-20.0, 0.0, 90.0]   # inclined toward the arm (the far edge is higher)
  size: [0.4, 0.3]
  color: [196, 178, 150]
cables:
- name: cable0
  radius: 0.004
  color: [30, 30, 32]
  control_points:
  - [-0.089, -0.053]
  - [-0.03, -0.007]
  - [0.03, 0.04]
  - [0.069, 0.033]
  - [0.076, -0.007]
  - [0.043, -0.033]
  - [0.01, -0.007]
  - [-0.016, 0.04]
  - [-0.049, 0.066]
  connectors:
    start:
      length: 0.02
      radius: 0.006
      color: [200, 200, 205]
    end:
      length: 0.02
      radius: 0.006
      color: [200, 200, 205]
camera:
  position: [0.42, 0.0, 0.52]
  look_at: [0.42, 0.0, 0.1]
  up_hint: [1.0, 0.0, 0.0]
occluders:
- name: cloth
  kind: sheet
  center: [-0.004, 0.02]
  yaw_deg: 15.0
  size: [0.07, 0.06, 0.001]
  color: [70, 110, 150]
  see_through: true
