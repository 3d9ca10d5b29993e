# Thesis per-lab values for Saarbrücken extended (parts A+B); layered over configs/default.yaml with --config saarbruecken_ext.
segment:
  window: 30
  gamma: 0.4
  delta: 0.09
  # The thesis tuned a fixed delta per lab; the default adaptive rule needs none.
  valley_rule: fixed
graph:
  fusion_distance_m: 4.0
  rewire_distance_loop_m: 4.25
  rewire_distance_m: 4.0
  passing_close_m: 0.7
