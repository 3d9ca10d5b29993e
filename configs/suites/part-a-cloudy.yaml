# A third of part-a.yaml for a loaded 2-core machine: the 4 part-A routes, cloudy, forward camera,
# the same 3 odometry draws (12 runs: 4 renders with their embedding, about 70 s each on a 2-core VM, and
# 8 runs on those renders' images and descriptors, a few seconds each). The runs are the same as part-a.yaml's
# cloudy forward runs, so the figures match that cell of the full suite.
#   make eval SUITE=part-a-cloudy
name: part-a-cloudy
data_root: ../../../shared/data/cold
# Each recording's labels name its building's room types (configs/buildings/).
recordings:
  - {trajectory: cold-freiburg_part_a_seq1_cloudy1, set: [label.building=freiburg_a]}
  - {trajectory: cold-freiburg_part_a_seq2_cloudy1, set: [label.building=freiburg_a]}
  - {trajectory: cold-saarbruecken_part_a_seq1_cloudy1, set: [label.building=saarbruecken_a]}
  - {trajectory: cold-saarbruecken_part_a_seq2_cloudy1, set: [label.building=saarbruecken_a]}
conditions: [cloudy]
cameras: [forward]
odometry_noise: [realistic]
draws: [17, 18, 19]
set: [label.detector=groundtruth]
queries: ../../tests/data/queries_cold_a.yaml
vpr: [../../../shared/data/vpr-corridor]
