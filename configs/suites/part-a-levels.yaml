# The cloudy part-A recordings at the other odometry levels: 2x (every spread of realistic doubled) and
# protocol (TopoSIGMA's alpha, 4-8x noisier than a real robot), both cameras, the same 3 draws (48 runs).
# The map issue asks for its table at 2x, and at protocol for precision >= 0.95 with the optimised ATE
# never above the raw one. The renders and their descriptors are part-a.yaml's (one per recording,
# condition and camera, whatever the odometry), so after `make eval` only the light steps run:
#   make eval SUITE=part-a-levels
name: part-a-levels
data_root: ../../../shared/data/cold
# Each recording's labels name its building's room types (configs/buildings/).
recordings:
  - {trajectory: cold-freiburg_part_a_seq1_cloudy1, set: [label.building=freiburg_a]}
  - {trajectory: cold-freiburg_part_a_seq2_cloudy1, set: [label.building=freiburg_a]}
  - {trajectory: cold-saarbruecken_part_a_seq1_cloudy1, set: [label.building=saarbruecken_a]}
  - {trajectory: cold-saarbruecken_part_a_seq2_cloudy1, set: [label.building=saarbruecken_a]}
conditions: [cloudy]
cameras: [forward, panoramic]
odometry_noise: [2x, protocol]
draws: [17, 18, 19]
set: [label.detector=groundtruth]
queries: ../../tests/data/queries_cold_a.yaml
