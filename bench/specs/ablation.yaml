# The ablation of every default-mode idea, each switched off alone (exploration.disabled_ideas),
# over the four case studies and 6 seeded random scenes, in default mode (the paper's method
# against the default one is `cabletouch bench`'s table). (4 + 6) scenes x (1 + 16) = 170 runs:
# what this 2-core machine runs in an hour (a random scene takes 10-40 s of CPU); on a cluster
# raise random.count to 30 or more.
#   cabletouch sweep bench/specs/ablation.yaml --out runs/ablation [--engine ray --address auto]
#   cabletouch sweep report runs/ablation
name: ablation
scenes:
  builtin: [cs1_clear, cs1_occluded, cs2_clear, cs2_occluded]
  random: {first_seed: 1000, count: 6}
modes: [default]
ablation: all   # every idea of behaviours.backends.IDEAS the default mode uses (not DEFAULT_OFF)
