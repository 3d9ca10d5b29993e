# How far a figure of the CI suite may move the wrong way before .ci/run fails (absolute, in the
# figure's own unit). One run per camera: shares move in steps of 1/segments or 1/closures.
default: 0.05
measures:
  ate_raw_m: 0.25
  ate_opt_m: 0.25
  map_bytes: 4096
  lc_pair_gt_distance_median_m: 0.5
  lc_pair_gt_distance_max_m: 0.5
  over_segmentation: 0.2
