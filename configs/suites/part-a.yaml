# The part-A suite: the numbers the issues quote. 4 COLD part-A routes (Freiburg and Saarbrücken, seq1-2)
# rendered under 3 lighting conditions = the 12 part-A recordings, each with the forward and the
# panoramic camera and 3 independent odometry draws (72 runs: 24 renders with their embedding, about 70 s each on
# a 2-core VM, and 48 runs on their images and descriptors, 2 s each; 32 min in all). `make eval` runs it:
#   vtslam evaluate suite configs/suites/part-a.yaml -o eval/part-a
# Paths are relative to this file; data_root is ../shared/data/cold of the repository.
name: part-a
data_root: ../../../shared/data/cold
# Each recording's labels name its building's room types (configs/buildings/).
recordings:
  - {trajectory: cold-freiburg_part_a_seq1_cloudy1, set: [label.building=freiburg_a]}
  - {trajectory: cold-freiburg_part_a_seq2_cloudy1, set: [label.building=freiburg_a]}
  - {trajectory: cold-saarbruecken_part_a_seq1_cloudy1, set: [label.building=saarbruecken_a]}
  - {trajectory: cold-saarbruecken_part_a_seq2_cloudy1, set: [label.building=saarbruecken_a]}
conditions: [cloudy, sunny, night]
cameras: [forward, panoramic]
# simulate.odometry_noise levels: realistic (the default), 2x, protocol (TopoSIGMA's alpha), none
odometry_noise: [realistic]
# seeds of the odometry noise (simulate.odometry_seed); 17 is the protocol's own
draws: [17, 18, 19]
# the simulator knows what each frame shows: label with its ground truth, not the SSD detector
set: [label.detector=groundtruth]
queries: ../../tests/data/queries_cold_a.yaml
vpr: [../../../shared/data/vpr-corridor]
