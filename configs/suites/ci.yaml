# The CI suite: one short recording (Saarbrücken part A seq1, 997 frames, cloudy) with both cameras and
# one odometry draw at realistic noise: 2 runs, about 4 min with its renders on an idle 2-core VM (20 min loaded).
# `.ci/run` runs it after `make test` against ci-baseline.json with ci-tolerance.yaml; regenerate the
# baseline (after a change meant to move the figures) with:  make ci-baseline
name: ci
data_root: ../../../shared/data/cold
recordings:
  - {trajectory: cold-saarbruecken_part_a_seq1_cloudy1, set: [label.building=saarbruecken_a]}
conditions: [cloudy]
cameras: [forward, panoramic]
odometry_noise: [realistic]
draws: [17]
set: [label.detector=groundtruth]
queries: ../../tests/data/queries_cold_a.yaml
vpr: [../../../shared/data/vpr-corridor]
