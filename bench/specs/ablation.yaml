# The ablation of every default-mode idea, each switched off alone (exploration.disabled_ideas),
# over the four case studies and 30 seeded random scenes, in default mode (the paper's method
# against the default one is `cabletouch bench`'s table). (4 + 30) scenes x (1 + 16) = 578 runs:
# 1 h 40 min on a 2-core machine with 2 local workers (a random scene takes 5-60 s of CPU); the
# README's ablation table. Lower random.count for a quick look (6: 170 runs, about 25 min).
#   cabletouch sweep bench/specs/ablation.yaml --out runs/ablation [--engine ray --address auto]
#   cabletouch sweep report runs/ablation
name: ablation
scenes:
  builtin: [cs1_clear, cs1_occluded, cs2_clear, cs2_occluded]
  random: {first_seed: 1000, count: 30}
modes: [default]
ablation: all   # every idea of behaviours.backends.IDEAS the default mode uses (not DEFAULT_OFF)
