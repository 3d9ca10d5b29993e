# Thesis per-lab values for Saarbrücken part A; layered over configs/default.yaml with --config saarbruecken_a.
segment:
  window: 30
  gamma: 0.5
  delta: 0.11
  # The thesis tuned a fixed delta per lab; the default adaptive rule needs none.
  valley_rule: fixed
graph:
  fusion_distance_m: 3.0
  rewire_distance_loop_m: 1.25
  rewire_distance_m: 1.0
  passing_close_m: 0.55
label:
  # The room types of Saarbrücken's part A (configs/buildings/saarbruecken_a.yaml).
  building: saarbruecken_a
