# The paper's cell: Motoman SIA5F on an FS100, RealSense D435i, SUNTouch 6 x 2 at 1 kHz.
# Calibration values are those of the laboratory's mount: re-measure on your cell.
name: real

parameters:
  mode: default
  d_min: 0.015
  d_m: 0.020
  t_P: 0.008
  t_H: 0.0011
  delta_y: 0.010
  delta_z: 0.0015
  theta_deg: 15

camera:
  backend: real
  width: 1280
  height: 720
  depth_width: 848
  depth_height: 480
  fps: 30
  warmup_frames: 30

arm:
  backend: real
  host: 192.168.255.1
  motion_port: 50240
  state_port: 50241
  byte_order: big             # the FS100 swaps bytes relative to the DX100
  reply_timeout_s: 1.0
  start_traj_timeout_s: 10.0  # START_TRAJ_MODE answers once servo power is on (seconds)
  acceleration_limit: 3.0
  jerk_limit: 30.0
  control_period_s: 0.001

tactile:
  backend: real
  port: /dev/ttyUSB0
  baud: 1000000
  rows: 6                   # must match the finger: checked at connect (docs/suntouch.md)
  cols: 2
  poll_rate_hz: 1000
  pacing: schedule          # schedule (poll_rate_hz) | on-answer (as fast as the finger answers)
  frame_timeout_s: null     # null: derived from the round trip measured at connect ...
  frame_timeout_bounds_s: [0.005, 0.1]   # ... within these bounds
  bias_timeout_s: null      # null: 3 x what 110 frames take at the measured rate + 0.5 s ...
  bias_timeout_bounds_s: [1.0, 10.0]     # ... within these bounds
  low_latency: true         # request ASYNC_LOW_LATENCY (setserial low_latency); result reported
  slow_round_trip_s: 0.004  # a slower answer round trip warns and names the fix
  pitch_m: 0.004

calibration:
  flange_T_camera: {xyz: [-0.03, 0.0, 0.05], rpy_deg: [-90.0, 0.0, -90.0]}   # optical z along the approach
  flange_T_pad: {xyz: [0.085, 0.0, 0.0], rpy_deg: [-90.0, 0.0, 90.0]}      # face 8.5 cm out, z back to the flange
  tactile: {gain_m_per_V: 0.002, offset_m: 0.0}

safety:
  workspace: {min: [0.15, -0.35, 0.0], max: [0.75, 0.35, 0.80]}
  max_depth_below_plane_m: 0.003
  max_pad_deformation_m: 0.0025
  velocity_scaling: 0.1
  joint_margin_deg: 5.0

perception:
  segmentation: foundation
  model_dir: models                # foundation models: see README "Foundation models"
  detector_dir: Florence-2-base    # onnx-community/Florence-2-base, inside model_dir
  segmenter_dir: sam2.1-hiera-tiny # a SAM2 export (any of the three families)
  model_variant: fp32              # fp32 | fp16 | quantized | int8 | uint8 | q4 | q4f16 | bnb4
  num_beams: null                  # null: 3, as Florence-2's reference code; 1 is greedy
  providers: [CUDAExecutionProvider, CPUExecutionProvider]
  prompt: shelf and cables

run:
  tick_period_s: 0.02
  out_dir: runs
