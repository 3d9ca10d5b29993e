# Thesis per-lab values for Freiburg part A; layered over configs/default.yaml with --config freiburg_a.
segment:
  window: 30
  gamma: 0.5
  delta: 0.11
  # The thesis tuned a fixed delta per lab; the default adaptive rule needs none.
  valley_rule: fixed
graph:
  fusion_distance_m: 3.5
  rewire_distance_loop_m: 3.0
  rewire_distance_m: 2.5
  passing_close_m: 0.7
label:
  # The room types of Freiburg's part A (configs/buildings/freiburg_a.yaml).
  building: freiburg_a
