# The 30 seeded random scenes (seeds 1000-1029) in default mode: the figures of
# docs/random_scenes.md and the README (feelable completeness, centreline mean, topology).
# 30 runs: 6-10 min on a 2-core machine with 2 local workers.
#   cabletouch sweep bench/specs/random30.yaml --out runs/random30 --workers 2
#   cabletouch sweep report runs/random30
name: random30
scenes:
  random: {first_seed: 1000, count: 30}
modes: [default]
