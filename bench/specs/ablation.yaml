# The ablation of every default-mode idea, each switched off alone (exploration.disabled_ideas),
# over the four case studies and 30 seeded random scenes; the baseline arm in both modes gives
# default minus paper on the same scenes. (4 + 30) scenes x (2 + 15) = 578 runs.
#   cabletouch sweep bench/specs/ablation.yaml --out runs/ablation [--engine ray --address auto]
#   cabletouch sweep report runs/ablation
name: ablation
scenes:
  builtin: [cs1_clear, cs1_occluded, cs2_clear, cs2_occluded]
  random: {first_seed: 1000, count: 30}
modes: [paper, default]
ablation: all   # every idea of behaviours.backends.IDEAS the default mode uses (not DEFAULT_OFF)
