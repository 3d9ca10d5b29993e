# Thesis per-lab values for Freiburg extended (parts A+B); layered over configs/default.yaml with --config freiburg_ext.
segment:
  window: 30
  gamma: 0.4
  delta: 0.09
  # The thesis tuned a fixed delta per lab; the default adaptive rule needs none.
  valley_rule: fixed
graph:
  fusion_distance_m: 2.0
  rewire_distance_loop_m: 3.5
  rewire_distance_m: 3.5
  passing_close_m: 0.7
