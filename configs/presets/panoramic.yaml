# Panoramic camera preset: a 360° camera (COLD's omnidirectional camera, unwrapped) end to end.
# Layered over configs/default.yaml with --config panoramic (then lab files, then --set).
# Measured on rendered COLD part A, default odometry noise (freiburg seq1 cloudy / seq2 cloudy /
# saarbruecken seq2 cloudy / freiburg seq1 night): loop closures 4/8/3/2, all tying true revisit segments
# (7 of fr2's 8 matched frame pairs are revisit pairs; the 8th, 0.25 m apart, is 1.6 m of true travel
# from its match, under the truth's 3 m, where the odometry measured 3.3 m), node ATE
# 2.12->1.57, 5.13->1.96, 10.51->4.48, 5.89->4.47 m; the forward camera then closed no loop on these
# recordings (its views now do: graph.loop_heading). The settings below replace defaults that do not suit
# panoramas.
# Places (vtslam evaluate segments, 12 rendered part-A recordings: 4 routes x cloudy/sunny/night): boundary
# F1 0.64 (min 0.49), purity 0.96, rooms covered 0.99, 1.81 segments per room visit; the forward camera with
# the defaults reaches F1 0.39, its turns on the spot making valleys as deep as doorways. delta 0.015 gives
# F1 0.76 (min 0.50) and 1.31 segments per visit, but the maps then cover fewer rooms (0.96; Freiburg seq2
# cloudy 0.75) and doorways (0.92 against 0.94), and that recording's 8 closures fall to 2.

simulate:
  # Render cylindrical 360° panoramas instead of the forward camera's 320×240 views.
  projection: panoramic
  # Panorama width (px): 512 columns = 0.70° each, the visual compass's resolution.
  panorama_width: 512
  # Panorama height (px): 160 rows (vertical field of view 90°, square pixels).
  panorama_height: 160

embed:
  # Rotation-invariant panorama descriptor (circular padding, banded column harmonics, 2304-d):
  # a place revisited facing the other way still matches.
  encoder: efficientnet-lite0-pano
  # Short side (px) = the panorama's height: no resizing, about the cost of a 320×240 perspective frame.
  short_side_px: 160

segment:
  # Minimum fall/rise of a lambda2 valley (fraction of n/(n-1)): consecutive panoramas are far more
  # alike than forward views (a turn changes nothing), so the default 0.05 finds almost no valleys.
  # 0.01 gives the map more places to close loops at (boundary F1 0.60-0.73, purity 0.97-0.98);
  # 0.02 follows the rooms better (F1 0.77-1.00, purity 0.87-0.98) but closes fewer loops.
  delta: 0.01
  # Start a segment at the best normalised-cut split of the valley frame's window (sharper on panoramas).
  boundary: ncut

graph:
  # Compare places on frame-level evidence (frames every evidence_spacing_m, sequence similarity):
  # segments' three keyframes miss most panoramic revisits.
  evidence: frames
  # Largest heading difference (rad) between two compared frames: π = any, a panorama sees all round.
  evidence_max_dtheta_rad: 3.14159
  # Frames (odd) in the sequence similarity of two evidence frames, every sequence_stride_frames (2):
  # 5 frames, not the default 11. A panorama sees a place from wherever the robot crosses it, but a long
  # sequence also asks that both visits drove the same way at the same speed: most true revisits 0.03-0.4 m
  # apart matched frame to frame at cosine 0.95-0.98 while their 11-frame similarity stayed below 0.92.
  # On the 12 part-A recordings x 3 realistic draws (tuned on 3 cloudy ones; the other 9 in brackets),
  # 11 frames at 0.92 -> 5 at 0.94: closure recall 0.29 -> 0.41 (0.29 -> 0.41), precision 1.00 both,
  # optimised/raw node ATE mean 0.58 -> 0.46 (0.66 -> 0.47) and worst 2.68 -> 1.39, nodes per room
  # instance 2.63 -> 2.38, edge paths through walls 0.125 -> 0.096, query R@1 0.95 -> 0.94. 3 frames at
  # 0.95 did as well there but missed the one closure of the small 256x80 office (similarity 0.944).
  sequence_frames: 5
  # Least sequence similarity for a closure: the rotation-invariant descriptors of different places
  # are more alike than the perspective ones. 0.94 over 5 frames kept every closure true, but every
  # closure it missed failed there ("no candidate looks alike"); 0.92 then needs fuse_min_place_similarity.
  frame_min_similarity: 0.92
  # A closure fuses only places alike as wholes (their segments' mean descriptors at cosine 0.94); below,
  # it ties the two frames and the segment stays a place. At 0.92 a segment that begins in the room the
  # robot is leaving matches that room there: 49 of 326 closures on the part-A renders fused places of
  # different rooms (2 of 185 at 0.94), and rooms covered fell to 0.93. On the 12 part-A recordings x 3
  # realistic draws, 0.94 alone -> 0.92 with this rule (chosen on them; nothing held out): recall
  # 0.41 -> 0.69, 185/185 -> 318/320 closures true (28 ties), optimised/raw node ATE 0.39 (worst 0.98) ->
  # 0.37 (0.99), draws above 0.5 of raw 10 -> 6, nodes per room instance 2.38 -> 1.91, rooms covered
  # 0.99 -> 0.98, doorway coverage 0.91 -> 0.86; at 2x worst optimised/raw 0.66 -> 0.46. With rivals
  # matched at the chosen place's spot no longer rivals (build-graph): recall 0.71, 333/335 true.
  fuse_min_place_similarity: 0.94
  # The loop factor's heading from the two panoramas (visual compass), whatever the encoder.
  loop_heading: panorama
  # Refuse a closure whose two panoramas line up worse than this at the compass's turn (not one spot).
  min_compass_agreement: 0.36
  # Keep every closure that passed appearance and the compass: the pose-graph check (robust weight at
  # least 0.3 under the Cauchy kernel) refused true panoramic closures 0.1 m apart at 3.4 sigma.
  min_loop_weight: 0.0
  # No final solve between the matched frames (graph.pair_loop_sigma_m): a panoramic loop ties two frames
  # as taken at one spot, which they are only to 0.04-0.45 m, and the compass gives no distance. On the 12
  # part-A recordings x 3 realistic draws it made the maps worse: optimised/raw node ATE 0.351 (worst 0.989,
  # 6 draws above 0.5) -> 0.365 (0.905, 7) at 0.2 m / 0.08 rad, 0.388 (0.979, 7) at 0.5 m / 0.12 rad; edge
  # paths through walls 0.065 -> 0.080 / 0.091. At 0.2 m / 0.15 rad 0.388 (1.003, 7), walls 0.080; at 0.1 m /
  # 0.04 rad 0.337 (0.797, 5), walls 0.070. Probes at 0.1 / 0.04: every loop at its true offset 0.338 (0.778,
  # 7), walls 0.053; at the offset two-view geometry on the cylinder measures (0.02 m median error against
  # 0.12 m for "one spot") 0.340 (0.808, 8), walls 0.059: the loops' offsets are not what holds these maps back.
  pair_loop_sigma_m: null
