# Nodes of rendered COLD part-A maps as `vtslam label --set label.detector=groundtruth` sees them (default
# label config: frames: segments, frame_stride: 2), for the query regression test (tests/core/test_semantic_cold.py).
# Made from /tmp/vtslam-eval/runs/<map>/ (frames + descriptors of the rendered recordings) with
# `vtslam segment R && vtslam build-graph R --set graph.poses=gt && vtslam label R --set label.detector=groundtruth`:
# per node its majority ground-truth category, the number of frames labelled and, per class, in how many of
# them the simulator saw it (the groundtruth detector's confidence is 1).
maps:
  freiburg_seq1_cloudy:
    - {category: CR, frames: 62, seen: {"book": 58, "potted plant": 10, "clock": 7}}
    - {category: PA, frames: 21, seen: {"book": 18, "clock": 16, "potted plant": 15}}
    - {category: PA, frames: 37, seen: {"bench": 12, "book": 9}}
    - {category: CR, frames: 110, seen: {"bench": 56, "potted plant": 40, "clock": 13, "laptop": 7}}
    - {category: 2PO, frames: 42, seen: {"chair": 37, "laptop": 36, "tv": 1}}
    - {category: 2PO, frames: 46, seen: {"tv": 37, "keyboard": 5}}
    - {category: CR, frames: 29, seen: {"clock": 7}}
    - {category: CR, frames: 52, seen: {"clock": 23, "potted plant": 18}}
    - {category: CR, frames: 30, seen: {"potted plant": 28}}
    - {category: ST, frames: 28, seen: {"potted plant": 21, "toilet": 9}}
    - {category: ST, frames: 20, seen: {"toilet": 20, "sink": 1}}
    - {category: TL, frames: 18, seen: {"toilet": 15, "sink": 1}}
    - {category: TL, frames: 79, seen: {"toilet": 20, "potted plant": 7, "sink": 6}}
    - {category: ST, frames: 48, seen: {"potted plant": 20}}
    - {category: CR, frames: 22, seen: {"potted plant": 5}}
    - {category: CR, frames: 112, seen: {"bench": 60, "potted plant": 46, "tv": 33, "clock": 13}}
  freiburg_seq1_sunny:
    - {category: CR, frames: 62, seen: {"book": 58, "potted plant": 10, "clock": 7}}
    - {category: PA, frames: 23, seen: {"book": 20, "clock": 18, "potted plant": 17}}
    - {category: PA, frames: 37, seen: {"bench": 12, "book": 9}}
    - {category: CR, frames: 111, seen: {"bench": 56, "potted plant": 41, "clock": 12, "laptop": 8}}
    - {category: CR, frames: 11, seen: {"laptop": 11, "chair": 10}}
    - {category: 2PO, frames: 32, seen: {"chair": 28, "laptop": 26, "tv": 1}}
    - {category: 2PO, frames: 44, seen: {"tv": 35, "keyboard": 5}}
    - {category: CR, frames: 29, seen: {"clock": 7}}
    - {category: CR, frames: 83, seen: {"potted plant": 47, "clock": 24}}
    - {category: ST, frames: 26, seen: {"potted plant": 20, "toilet": 8}}
    - {category: ST, frames: 21, seen: {"toilet": 21, "sink": 1}}
    - {category: TL, frames: 18, seen: {"toilet": 15, "sink": 1}}
    - {category: TL, frames: 79, seen: {"toilet": 19, "potted plant": 7, "sink": 6}}
    - {category: ST, frames: 46, seen: {"potted plant": 19}}
    - {category: CR, frames: 23, seen: {"potted plant": 6}}
    - {category: CR, frames: 111, seen: {"bench": 60, "potted plant": 45, "tv": 32, "clock": 13}}
  freiburg_seq1_night:
    - {category: CR, frames: 60, seen: {"book": 56, "potted plant": 9, "clock": 6}}
    - {category: PA, frames: 23, seen: {"book": 20, "clock": 17, "potted plant": 16}}
    - {category: PA, frames: 38, seen: {"bench": 11, "book": 10}}
    - {category: CR, frames: 113, seen: {"bench": 57, "potted plant": 41, "clock": 12, "laptop": 8}}
    - {category: 2PO, frames: 52, seen: {"chair": 37, "laptop": 35, "tv": 11, "keyboard": 5}}
    - {category: 2PO, frames: 31, seen: {"tv": 24, "keyboard": 1}}
    - {category: CR, frames: 31, seen: {"clock": 7}}
    - {category: CR, frames: 54, seen: {"clock": 23, "potted plant": 19}}
    - {category: CR, frames: 30, seen: {"potted plant": 28}}
    - {category: ST, frames: 25, seen: {"potted plant": 19, "toilet": 8}}
    - {category: ST, frames: 21, seen: {"toilet": 21, "sink": 1}}
    - {category: TL, frames: 19, seen: {"toilet": 16, "sink": 1}}
    - {category: TL, frames: 79, seen: {"toilet": 19, "potted plant": 7, "sink": 6}}
    - {category: ST, frames: 45, seen: {"potted plant": 18}}
    - {category: CR, frames: 24, seen: {"potted plant": 6}}
    - {category: CR, frames: 111, seen: {"bench": 60, "potted plant": 45, "tv": 32, "clock": 13}}
  freiburg_seq2_cloudy:
    - {category: CR, frames: 64, seen: {"potted plant": 14, "book": 7}}
    - {category: PA, frames: 27, seen: {"book": 24, "potted plant": 21, "keyboard": 4, "laptop": 4, "tv": 4, "clock": 1}}
    - {category: PA, frames: 38, seen: {"potted plant": 10, "bench": 2, "book": 2, "clock": 2}}
    - {category: PA, frames: 33, seen: {"potted plant": 33, "bench": 14}}
    - {category: CR, frames: 34, seen: {"bench": 29, "potted plant": 29, "tv": 12, "clock": 9, "chair": 7, "book": 6, "laptop": 6}}
    - {category: LO, frames: 61, seen: {"book": 44, "chair": 30, "potted plant": 23, "tv": 9, "laptop": 5}}
    - {category: LO, frames: 30, seen: {"potted plant": 30, "bench": 3}}
    - {category: CR, frames: 18, seen: {"potted plant": 15, "clock": 8}}
    - {category: CR, frames: 108, seen: {"bench": 50, "clock": 32, "chair": 6, "laptop": 5, "potted plant": 4, "tv": 1}}
    - {category: 2PO, frames: 53, seen: {"laptop": 49, "chair": 47, "tv": 14, "keyboard": 13}}
    - {category: 2PO, frames: 46, seen: {"tv": 17, "clock": 8}}
    - {category: CR, frames: 34, seen: {"bench": 8, "clock": 3, "tv": 1}}
    - {category: CR, frames: 13, seen: {"tv": 9, "mouse": 5, "bench": 4}}
    - {category: 2PO, frames: 34, seen: {"tv": 18, "laptop": 13, "keyboard": 10, "bench": 8, "chair": 7, "mouse": 1}}
    - {category: 1PO, frames: 22, seen: {"laptop": 14, "keyboard": 12, "bench": 2}}
    - {category: 1PO, frames: 41, seen: {"laptop": 21, "chair": 18, "keyboard": 15, "mouse": 13, "tv": 5}}
    - {category: 2PO, frames: 29, seen: {"keyboard": 22, "laptop": 22, "mouse": 22, "chair": 19, "tv": 1}}
    - {category: CR, frames: 31, seen: {"bench": 7, "keyboard": 3, "tv": 3}}
    - {category: CR, frames: 77, seen: {"bench": 18, "potted plant": 6}}
    - {category: ST, frames: 26, seen: {"potted plant": 26}}
    - {category: TL, frames: 70, seen: {"toilet": 40, "sink": 6, "potted plant": 1}}
    - {category: TL, frames: 36, seen: {"potted plant": 8}}
    - {category: ST, frames: 32, seen: {"potted plant": 2}}
    - {category: CR, frames: 29, seen: {"bench": 8}}
    - {category: CR, frames: 137, seen: {"potted plant": 75, "bench": 70, "clock": 53, "microwave": 21, "laptop": 12, "keyboard": 7, "chair": 4}}
  saarbruecken_seq1_cloudy:
    - {category: CR, frames: 69, seen: {"bench": 46, "potted plant": 20, "clock": 11}}
    - {category: CR, frames: 39, seen: {"bench": 15, "clock": 4}}
    - {category: CR, frames: 13, seen: {"clock": 10}}
    - {category: CR, frames: 94, seen: {"potted plant": 39, "toilet": 23, "clock": 10, "chair": 4, "mouse": 4, "laptop": 2, "keyboard": 1}}
    - {category: 2PO, frames: 28, seen: {"chair": 28, "mouse": 28, "keyboard": 21, "laptop": 7, "tv": 2}}
    - {category: 2PO, frames: 45, seen: {"chair": 20, "mouse": 20, "tv": 7, "keyboard": 4, "laptop": 2}}
    - {category: CR, frames: 30, seen: {"potted plant": 12, "clock": 5}}
    - {category: PA, frames: 74, seen: {"clock": 32, "potted plant": 7, "book": 3}}
    - {category: PA, frames: 54, seen: {"laptop": 23, "chair": 10, "clock": 8}}
    - {category: CR, frames: 75, seen: {"bench": 37, "clock": 23, "potted plant": 5, "toilet": 3}}
