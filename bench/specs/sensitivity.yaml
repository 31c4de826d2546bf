# Sensitivity of the default mode to the seed's step Δy (parameters.delta_y) and rotation θ
# (parameters.theta_deg): a 3 x 3 grid over the two occluded case studies (where the pad explores
# the most) and 4 seeded random scenes. (2 + 4) scenes x (1 + 9) arms = 60 runs
# (the baseline is the seed's Δy = 10 mm, θ = 15°).
#   cabletouch sweep bench/specs/sensitivity.yaml --out runs/sensitivity [--engine ray ...]
#   cabletouch sweep report runs/sensitivity   # figures/vs_parameters_delta_y.png, ..._theta_deg
name: sensitivity
scenes:
  builtin: [cs1_occluded, cs2_occluded]
  random: {first_seed: 1000, count: 4}
modes: [default]
grid:
  parameters.delta_y: [0.005, 0.010, 0.020]
  parameters.theta_deg: [7.5, 15.0, 30.0]
