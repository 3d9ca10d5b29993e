"""Online topological-map building: segments → places, loop closures, a pose graph, rewiring.

Segments arrive in time order. Each segment's representative frame is a candidate place. Existing
places that are geometrically compatible (Mahalanobis distance under the propagated covariance
with odometry poses; the node-fusion distance with ground-truth poses) are found through a k-d tree
of the visited place poses, ranked by the thesis's combined score (heading difference Δθ, visual
weight w = 0.5 (1 − Δθ/π), score = (1 − w)·distance + w·visual distance) and the best one is
accepted only with visual confirmation: the keyframes of both places must look alike, by a margin
over every other candidate. An accepted closure fuses the places (both keyframe sets kept), adds a
loop edge and a robust loop factor, and the GTSAM pose graph is re-optimised. Otherwise a new node
is linked to the previous one, unless the segment's representative stands where the previous one's did
(within ``same_place_m`` in the raw odometry, which knows the way between them to half that), or
``same_path_share`` of its frames lie so near the previous segment's: the robot went on into a place, turned
and came back past that spot or over that ground facing the other way, and the segment is a further visit of
the place just left (``DecisionKind.STAY``). A segment that drove an older place's ground again (the same share
of its frames within ``revisit_radius_m`` of that place's in the map, each pair known to ``revisit_max_sigma_m``
through the odometry and the loops closed) joins that place by geometry alone (``DecisionKind.REVISIT``, an
accepted closure without a factor): a revisit a forward camera facing the other way cannot confirm, taken only
where the map leaves no doubt. The "passing close" rule links the current
place to an existing one the trajectory passes within ``passing_close_m`` of; rewiring splits an edge that a
new place lies close to. Every decision is logged with the numbers it was taken on.

What places are compared on (``evidence``): the keyframes of the places whose visits lie within the
gate (``segments``), or frame-level evidence (``frames``): frames every ``evidence_spacing_m`` of
travel of the new segment against those of every older segment nearby, previous place included,
only pairs facing the same way (a camera sees a place again only so), scored by a SeqSLAM-style
sequence similarity. On rendered COLD frames close same-facing revisits with ground-truth poses
that segments miss, but with odometry a gate wide enough for the drift lets frames of look-alike
places through (lower precision), and on the synthetic worlds, whose descriptors ignore heading,
they find fewer closures than segments: ``auto`` takes segments unless the images measure each
closure (below), which keeps the look-alikes out. With frame evidence and a forward
camera the pair a closure ties is, among the closing place's frames that look as alike as the best one
(``pair_tolerance``, opt-in), the one nearest the new frame in the map: a forward view fixes the line of sight,
not where along it the camera stood.

The loop factor ties the matched pair of frames as taken from one spot. With a forward camera the pair
also faced the same way; a rotation-invariant panorama descriptor matches a revisit facing any way (on
rendered COLD 80–90 % of true panoramic revisit pairs face the opposite way), so then the inputs carry
``compass``: the pair's heading difference measured from the images (the visual compass of
:mod:`vtslam_cli.core.mapping.panorama`), which the factor is composed with, and how well the two images line up
at that turn — a closure whose pair lines up worse than ``min_compass_agreement`` is refused (the views
were not taken at one spot).

A forward camera's best-looking pair of a revisit lies metres apart along the track (the view fixes the
line of sight, not where along it the camera stood), so with perspective images and a known camera the
inputs carry ``view_pose`` instead: where the newer frame's camera stood seen from the older one's,
measured from the two views (:mod:`vtslam_cli.core.mapping.view_pose`). The best-scored candidates
that look alike are checked in turn (``view_candidates``), each on up to ``view_pairs`` frame pairs (the
best-looking first, then the most alike and the nearest in the map by turns, where the odometry drifts
less than ``view_pair_max_sigma_m`` between them); a pair whose views agree on fewer than
``min_view_inliers`` matches does not see one scene and is refused, one the earlier visit passed no
nearer than ``view_revisit_m`` to is a view of the place and not a revisit (unless the newer segment's
track passed that near further on and the views of that pair agree: the closure then ties that pair), one
the views place
farther from where the raw odometry has it than the odometry's own drift between the two frames allows
(``view_odometry_chi2``; :class:`~vtslam_cli.core.mapping.odometry_noise.WheelDrift`) is a look-alike spot,
and the factor then ties the measured offset, re-measured from the frame of the earlier visit the robot
passed nearest.

With ``fuse_min_place_similarity`` a closure fuses only places that look alike as wholes (the best cosine
of their segments' mean descriptors): a segment that begins in the room the robot is leaving matches that
room where it begins, and fused, one room would lose its node. Below it the closure is a tie: the same loop
factor, but the segment becomes a new place (``DecisionKind.TIE``).

The pose graph has one variable per segment (the pose at its representative frame): a node that
fused several segments owns several variables, tied by loop factors, and its pose is their mean. Such a loop factor
carries the raw odometry within both segments, from each representative to the frame its pair matched; so the
final solve (``pair_loop_sigma_m``) also puts variables at the matched frames, in time order, joined by the
odometry at the recording's own noise level, and ties each loop between its own two frames at the views' error
(looser in heading: a camera's heading jitters about the base's motion, which the odometry measures), unless
that solve would undo a closure the online graph kept (the odometry drifted more than its noise model allows).

With odometry poses, a map whose pass found at least ``calibration_min_loops`` closures (those the
views measured: ``calibration_min_view_loops``, their offsets being known) is built a second time
from odometry corrected by the wheel-base and curvature errors those closures reveal
(:mod:`vtslam_cli.core.mapping.graph_build.calibration`): white odometry noise in the pose graph
cannot undo a systematic drift outside the loops it closes. The second pass also knows its odometry better:
its drift between two frames keeps of the two errors only what the closures left unknown
(:func:`~vtslam_cli.core.mapping.graph_build.calibration.residual_covariance`).
"""

from vtslam_cli.core.mapping.graph_build.builder import build_graph
from vtslam_cli.core.mapping.graph_build.candidates import combined_score, visual_similarity
from vtslam_cli.core.mapping.graph_build.types import (
    BuildResult,
    Evidence,
    GraphConfig,
    GraphInputs,
    LoopHeading,
    PoseSource,
)

__all__ = [
    "BuildResult",
    "Evidence",
    "GraphConfig",
    "GraphInputs",
    "LoopHeading",
    "PoseSource",
    "build_graph",
    "combined_score",
    "visual_similarity",
]
