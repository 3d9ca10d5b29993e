"""Fuse the topological maps of several recordings of one environment into one map.

The steps, for inputs ``G_0, G_1, …`` taken in :func:`processing_order` (fixed by their content, not
by the order given, so that the result does not depend on it; the first *given* input's pose frame
becomes the fused map's ``aligned`` frame, by a rigid fit of its optimised nodes onto its own poses):

1. **Registration** (skipped with ``assume_same_frame``): keyframes (or every frame, :class:`Views`)
   of ``G_k`` are matched to those of ``G_0 … G_{k−1}`` by descriptor (mutual nearest neighbours per
   pair of inputs); an SE(2) transform is estimated by RANSAC on the matched positions (two-point
   minimal samples) and refined by least squares on the inliers.
2. **Association**: every node looks up its ``k`` nearest counterparts in the other maps by a k-d
   tree and scores them as the thesis does, ``pose_weight · d / match_distance + visual_weight ·
   (1 − sim)``. The best passing counterpart of each node (in both directions, so the result does
   not depend on which map is "new") links the two; linked nodes fuse (complete linkage: a fused
   place never spans more than ``match_distance_m``), the others are inserted. A counterpart is a
   candidate only when the two places share at least ``match_min_views`` views (mutual
   nearest-neighbour frame matches that look alike, whose cameras the estimate puts within
   ``fusion_view_offset_m`` facing one way within ``appearance_max_turn_rad``): the maps still
   disagree by a metre or two after the joint optimisation, and by position alone 6 of 10 fusions
   tied frames more than 1.5 m apart or in different rooms.
3. **Joint optimisation** (GTSAM, Levenberg–Marquardt, robust factors, Huber by default): by default
   (``optimise_from: estimate``) each input is held to its own optimised map; with an
   input's odometry chain (:class:`OdometryChain`), one ``Pose2`` per visit, raw-odometry factors
   between consecutive visits and the input's loop closures as robust "same place" factors between
   the visits of one node; without, one pose per node and a factor per input edge measured from the
   input's estimate. Across inputs: a robust "same place" factor between the members of each fused
   node (zero translation, loose heading: a place may be passed either way) and an appearance factor
   between keyframes of two recordings that look alike and that the registration puts where one
   view is seen (their cameras stood at one pose), which pull together maps that a rigid
   registration could only align roughly. Association (2) and
   optimisation (3) alternate ``association_rounds`` times, associating at the optimised positions.
4. **Fusion**: a fused node's position is the mean of its members', its heading their circular mean
   (the thesis averaged headings without wrap-around), its keyframes theirs (capped, so a node's
   images do not grow without bound). Every input edge is kept between the fused nodes of its ends.
5. **Re-routing** (the thesis's): an edge of one recording that passes by a node only another
   recording inserted is split through that node when the directions agree (cosine of the angle
   between u→n and n→v above ``reroute_cosine``).

The steps live in :mod:`.register` (1), :mod:`.associate` (2, 3) and :mod:`.fuse` (4, 5); the
configuration and data types in :mod:`.types`.
"""

from __future__ import annotations

from vtslam_cli.core.mapping.align.fuse import align_graphs
from vtslam_cli.core.mapping.align.register import (
    mutual_descriptor_matches,
    mutual_matches,
    node_similarity,
    offset_frames,
    processing_order,
    ransac_se2,
    register,
    register_matches,
    shared_views,
    transform_graph,
)
from vtslam_cli.core.mapping.align.types import (
    AlignConfig,
    AlignResult,
    FusionEvidence,
    MatchViews,
    OdometryChain,
    OptimiseFrom,
    Registration,
    UndoneFusion,
    Views,
)

__all__ = [
    "AlignConfig",
    "AlignResult",
    "FusionEvidence",
    "MatchViews",
    "OdometryChain",
    "OptimiseFrom",
    "Registration",
    "UndoneFusion",
    "Views",
    "align_graphs",
    "mutual_descriptor_matches",
    "mutual_matches",
    "node_similarity",
    "offset_frames",
    "processing_order",
    "ransac_se2",
    "register",
    "register_matches",
    "shared_views",
    "transform_graph",
]
