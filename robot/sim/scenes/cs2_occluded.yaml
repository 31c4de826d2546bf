# CS2 (ii) of the paper: cs2_clear with occluders and a glare patch on the black cable
# (where the paper's SAM2 lost part of the black cable).
name: cs2_occluded
description: The cables of cs2_clear, a paper sheet over the black one, a block on the blue one, glare on the black one.
seed: 202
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
occluders:
  - name: paper
    kind: sheet
    center: [-0.06, -0.075]
    size: [0.06, 0.05, 0.0005]
    color: [235, 235, 230]
  - name: block
    kind: box
    center: [0.05, 0.045]
    yaw_deg: 10.0
    size: [0.05, 0.04, 0.03]
    elevation: 0.007
    color: [160, 40, 40]
glare:
  - center: [0.08, -0.075]
    radius: 0.02
    strength: 0.9
camera:
  position: [0.42, 0.0, 0.52]
  look_at: [0.42, 0.0, 0.10]
  up_hint: [1.0, 0.0, 0.0]
