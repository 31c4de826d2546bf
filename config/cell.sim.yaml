# The simulated cell: the default of every command.
# Every key is documented in app/config.py; unknown keys are errors.
name: sim

# The seed paper's parameter table (Tab. I).
parameters:
  mode: default          # paper | default
  d_min: 0.015           # m, stop when a new tactile point is this close to an endpoint
  d_m: 0.020             # m, voxel edge of the downsampling
  t_P: 0.008             # m, points closer than this are merged into their midpoint
  t_H: 0.0011            # m, curvature indicator threshold (cable vs flat support)
  delta_y: 0.010         # m, step along the cable between exploration points
  delta_z: 0.0015        # m, descent step (paper mode)
  theta_deg: 15          # deg, rotation of the search direction when nothing is felt

# Where the seed is silent.
exploration:
  safe_height_m: 0.02        # pad height above the plane for lateral moves
  max_steps_per_endpoint: 40
  rotation_cone_deg: 60      # the rotation search never goes past this from the last direction
  touch_threshold_m: 0.0002  # deformation that counts as "touched"
  descent_speed_m_s: 0.02
  max_descent_m: 0.04
  touch_retries: 2
  max_depth_below_plane_m: 0.003   # a descent ends here at the latest (inside safety's 0.004)
  # default mode only: its ideas (behaviours/backends.py IDEAS) can be switched off/on for ablations
  disabled_ideas: []
  enabled_ideas: []
  # the default policy's tuning (behaviours/policy.py), by idea
  registration_back_m: 0.025       # touch_registration: probe this far (arc) before the endpoint
  registration_min_extra_m: 0.005  # touch_registration: seen arc needed beyond the probe point
  probe_max_shift_m: 0.008         # probe_shift: a larger across-cable offset is a bad probe
  target_cone_deg: 60              # prediction: aim at the gap's other end only within this
  obstacle_height_radii: 2.0       # height_check: a stop higher (cable radii + margin) = obstacle
  support_height_radii: 0.5        # height_check: a "cable" stop lower (cable radii) = the support
  crossing_height_radii: 4.0       # crossing_step: up to this high = cable over cable
  crossing_max_steps: 3            # crossing_step: steps in a row over one crossing at most
  crossing_max_turn_deg: 60        # crossing_step: a felt point turning more = the other branch
  crossing_min_balance: 0.1        # crossing_step: column balance below this = a corner clip
  crossing_min_raise_m: 0.003      # crossing_step: over the flat cable's stop (the probe's less the lift seen) = raised
  other_cable_near_radii: 0.5      # other_cable: felt within this of another's seen body = it
  clearance_radius_m: 0.013        # visual_clearance: the pad face's half-length + 1 mm
  clearance_margin_m: 0.002        # visual_clearance: kept over what the camera sees standing
  arrival_cone_deg: 60             # directed_stop: arriving into an endpoint = within this
  join_exclude_d_min: 3.0          # join_stop: the start's own segment within 3 d_min ignored
  # splice_order: a visual end facing a gap a walk felt into is cut back to its registration
  # probe's felt point (one nothing was felt past loses only its endpoint)
  splice_probe_near_m: 0.005       # the probe's seen point this near the end's own segment
  splice_probe_back_m: 0.04        # and at most this much arc before the endpoint
  splice_min_gap_m: 0.002          # kept seen points this near the felt point are dropped
  splice_window_m: 0.03            # the cut is searched over this last arc of the end only
  splice_max_off_m: 0.006          # no cut when the felt point is farther than this from it

camera:
  backend: sim
  width: 1280
  height: 720

arm:
  backend: sim
  home_q: [0.0, 0.05624, 0.0, 0.05698, 0.0, -1.57154, 0.0]   # rad, IK seed for the camera home pose
  acceleration_limit: 3.0    # rad/s^2 per joint
  jerk_limit: 30.0           # rad/s^3 per joint
  control_period_s: 0.001

tactile:
  backend: sim               # sim | emulated-serial | real
  rows: 6
  cols: 2
  poll_rate_hz: 1000
  pacing: schedule          # schedule | on-answer (emulated-serial and real only)
  frame_timeout_s: null     # null: derived from the round trip measured at connect
  emulator_timing: instant  # emulated-serial: instant | low-latency | ftdi-1ms | ftdi-16ms | chunked | jittered | finger-500hz
  pitch_m: 0.004

calibration:
  flange_T_camera: {xyz: [-0.03, 0.0, 0.05], rpy_deg: [-90.0, 0.0, -90.0]}   # optical z along the approach
  flange_T_pad: {xyz: [0.085, 0.0, 0.0], rpy_deg: [-90.0, 0.0, 90.0]}      # face 8.5 cm out, z back to the flange
  tactile:   # volts -> metres per taxel (row-major 6 x 2): the simulated pad's factory calibration
    gain_m_per_V: [0.0020648, 0.0020607, 0.0020212, 0.0019313, 0.0019462, 0.0020353, 0.0019280, 0.0020719, 0.0020959, 0.0020181, 0.0019507, 0.0020471]
    offset_m: 0.0

safety:
  workspace: {min: [0.15, -0.35, 0.0], max: [0.75, 0.35, 0.80]}
  max_depth_below_plane_m: 0.004
  max_pad_deformation_m: 0.0025
  velocity_scaling: 1.0
  joint_margin_deg: 2.0

perception:
  segmentation: classical    # classical | foundation
  model_dir: models                # foundation models: see README "Foundation models"
  detector_dir: Florence-2-base    # onnx-community/Florence-2-base, inside model_dir
  segmenter_dir: sam2.1-hiera-tiny # a SAM2 export (any of the three families)
  model_variant: fp32              # fp32 | fp16 | quantized | int8 | uint8 | q4 | q4f16 | bnb4
  num_beams: null                  # null: 3, as Florence-2's reference code; 1 is greedy
  providers: [CPUExecutionProvider]
  prompt: shelf and cables

sim:
  calibration_error_m: 0.001   # what the application is told differs from the truth by this
  calibration_error_deg: 0.3
  seed: 0

run:
  tick_period_s: 0.02
  out_dir: runs
