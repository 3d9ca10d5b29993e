"""The online step of the map builder: the decision on each segment and the closure itself (its candidates:
:mod:`vtslam_cli.core.mapping.graph_build.candidates`).

See :mod:`vtslam_cli.core.mapping.graph_build` for the method.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from vtslam_cli.core.geometry import pose_rotation, relative, wrap_angle
from vtslam_cli.core.mapping.dead_reckoning import MotionNoise
from vtslam_cli.core.mapping.graph import Decision, DecisionKind, EdgeKind, Graph, PoseFrame, Trajectory
from vtslam_cli.core.mapping.graph_build.calibration import (
    Calibration,
    apply_calibration,
    fit_calibration,
    residual_covariance,
)
from vtslam_cli.core.mapping.graph_build.candidates import CandidateSearch, Scored
from vtslam_cli.core.mapping.graph_build.edge_paths import LinkCertainty, largest_position_variance, traversal_paths
from vtslam_cli.core.mapping.graph_build.types import BuildResult, GraphConfig, GraphInputs
from vtslam_cli.core.mapping.odometry_noise import WheelDrift
from vtslam_cli.core.mapping.pose_graph import LoopResidual, PoseGraph, Solver
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.errors import ShapeError

#: after a closure a node of the loop is examined for rewiring again once the optimisation has
#: moved it this far (m) since it was last examined; unmoved nodes would give the same answer.
_REWIRE_MOVE_M = 0.2


class _Builder(CandidateSearch):
    """The decisions of one build over the :class:`MapState`; :func:`build_graph` is its only user."""

    def step(self, seg: int) -> None:
        conf = self.conf
        self.add_variable(seg)
        if seg == 0:
            self.new_node(seg)
            self.decisions.append(Decision(seg, 0, (), -1, float("nan"), float("nan"), float("nan"), False,
                                           DecisionKind.FIRST, "first place of the map"))
            self.passing_close(seg)
            return
        prev_node = int(self.var_node[seg - 1])
        scored, min_similarity = self.scored_candidates(seg, prev_node)
        if not scored:
            self.no_candidate(seg, prev_node)
            return
        passing = [row for row in scored if row[5] >= min_similarity]
        if self.inp.view_pose is not None and passing:
            self.close_by_views(seg, scored, passing, prev_node)
            return
        chosen = passing[0] if passing else max(scored, key=lambda row: row[5])
        _, best, var, maha, dist, sim, frame_new, frame_old = chosen
        if passing and self.frame_evidence and self.inp.compass is None:
            frame_old = self.nearest_alike(seg, best, frame_new, frame_old, sim)
        rivals = self.rivals(chosen, scored)
        rival_sim = max((row[5] for row in rivals), default=float("nan"))
        margin = sim - rival_sim if rivals else float("nan")  # NaN: no rival to be confused with
        cand = tuple(row[1] for row in scored)
        fuse = self.fuses(seg, best)
        numbers = dict(
            distance_m=dist, **_candidate_numbers(scored), frame_new=int(frame_new), frame_old=int(frame_old),
        )
        if not passing:
            reason = (f"no candidate looks alike: best similarity {sim:.3f} (node {best}) < "
                      f"{min_similarity:.3f}")
        elif rivals and margin < conf.min_margin:
            rival = max(rivals, key=lambda row: row[5])[1]
            reason = (f"ambiguous: similarity {sim:.3f} to node {best} is only {margin:.3f} above node {rival} "
                      f"(< margin {conf.min_margin:.3f})")
        elif refusal := self.image_check(best, frame_new, frame_old, sim):
            reason = refusal
        elif (rejected := self.close_loop(seg, best, var, self.loop_frame_new, self.loop_frame_old, prev_node, fuse)
              ) is not None:
            reason = (f"loop with node {best} (similarity {sim:.3f}) rejected by the pose graph: its factor keeps "
                      f"robust weight {rejected.weight:.2f} < {conf.min_loop_weight:.2f} (residual "
                      f"{rejected.residual:.1f} σ){self.heading_note()}")
        else:
            over = (f"margin {margin:.3f} >= {conf.min_margin:.3f} over node {max(rivals, key=lambda r: r[5])[1]}"
                    if rivals else "no rival")
            why = (f"loop closed with node {best}: similarity {sim:.3f} >= {min_similarity:.3f}, {over}, "
                   f"distance {dist:.2f} m")
            if not self.gt_mode:
                why += f", Mahalanobis {maha:.2f}"
            why += self.heading_note() + self.tie_note(seg, best, fuse)
            self.closures.append((self.loop_frame_new, self.loop_frame_old, self.loop_seen()))
            numbers["frame_new"], numbers["frame_old"] = self.loop_frame_new, self.loop_frame_old
            numbers["loop_offset"] = tuple(float(v) for v in self.closures[-1][2])
            kind = DecisionKind.LOOP if fuse else DecisionKind.TIE
            self.decisions.append(Decision(seg, int(self.var_node[seg]), cand, best, maha, sim, margin, True, kind,
                                           why, **numbers))
            self.passing_close(seg)
            return
        node, kind, what, revisit = self.place_of(seg, prev_node)
        self.decisions.append(_revisited(Decision(seg, node, cand, best, maha, sim, margin, False, kind, reason + what,
                                                  **numbers), revisit))
        self.passing_close(seg)

    def no_candidate(self, seg: int, prev_node: int) -> None:
        """A new place: no older place lies within the gate."""
        conf = self.conf
        node, kind, what, revisit = self.place_of(seg, prev_node)
        gate_m = conf.evidence_gate_m if self.frame_evidence else conf.fusion_distance_m
        gate = f"{gate_m:.2f} m" if self.gt_mode else f"χ² {conf.gate_chi2:.2f}"
        found = "no same-facing frame" if self.frame_evidence else "no place"
        self.decisions.append(_revisited(Decision(seg, node, (), -1, float("nan"), float("nan"), float("nan"), False,
                                                  kind, f"{found} within the gate ({gate}){what}"), revisit))
        self.passing_close(seg)

    def close_by_views(self, seg: int, scored: list[Scored], passing: list[Scored], prev_node: int) -> None:
        """Close the loop with the first of the ``view_candidates`` best-scored candidates that look alike
        whose views agree (:meth:`image_check`) and that the pose graph keeps; else a new place.

        The two views' geometry, not a margin over rivals, tells look-alike places apart: between views
        of one place far more matches agree with one planar motion than between views of two.
        """
        conf = self.conf
        cand = tuple(row[1] for row in scored)
        # the place just left only when the robot came back to it round a loop, and last: a forward segment
        # often ends a few metres past a doorway and the next begins in the room beyond, so two such segments
        # share a view where they meet; fused, the two rooms would become one node (the built-in office lost
        # its kitchen and an office so). Frame evidence keeps only the pairs of a loop with it
        # (:meth:`frame_candidates`); segment evidence never offers it. Tried after the older places (and
        # beyond their ``view_candidates``): a closure with the place just left spans only the loop back to
        # it, one with an older place more of the route. And tied, never fused: the segment goes on past the
        # loop into the places beyond, and fused with it the place would take them in (on the small rendered
        # office the second office became a corridor node so).
        back = [row for row in passing if row[1] == prev_node]
        tried = [row for row in passing if row[1] != prev_node][: conf.view_candidates] + back
        refusals: list[str] = []
        for rank, (_, node, var, maha, dist, best_sim, best_new, best_old) in enumerate(tried):
            others = [p for p in self.pair_options.get(node, [])
                      if p[:2] != (best_new, best_old) and self.other_pairs_allowed(p[0], p[1])]
            pairs = [(best_new, best_old, best_sim), *others[: conf.view_pairs - 1]]
            for k, (frame_new, frame_old, sim) in enumerate(pairs):
                # the frames around the pair are tried for the best-scored candidate's best-looking pair only:
                # each try matches two images (up to some 60 ms with the motion search), and the others are
                # mostly look-alike places whose every frame fails
                refusal = self.image_check(node, frame_new, frame_old, sim, retry=rank == 0 and k == 0)
                if not refusal:
                    break
                refusals.append(refusal)
            else:
                continue
            fuse = node != prev_node and self.fuses(seg, node)
            if (rejected := self.close_loop(seg, node, var, self.loop_frame_new, self.loop_frame_old, prev_node,
                                            fuse)) is not None:
                refusals.append(f"loop with node {node} (similarity {sim:.3f}) rejected by the pose graph: its factor "
                                f"keeps robust weight {rejected.weight:.2f} < {conf.min_loop_weight:.2f} (residual "
                                f"{rejected.residual:.1f} σ){self.heading_note()}")
                continue
            self.closures.append((self.loop_frame_new, self.loop_frame_old, self.loop_seen()))
            why = (f"loop closed with node {node}: similarity {sim:.3f}, distance {dist:.2f} m"
                   + ("" if self.gt_mode else f", Mahalanobis {maha:.2f}") + self.heading_note()
                   + self.tie_note(seg, node, fuse, just_left=node == prev_node))
            self.decisions.append(Decision(
                seg, int(self.var_node[seg]), cand, node, maha, sim, float("nan"), True,
                DecisionKind.LOOP if fuse else DecisionKind.TIE, why, distance_m=dist,
                **_candidate_numbers(scored), frame_new=self.loop_frame_new, frame_old=self.loop_frame_old,
                loop_offset=tuple(float(v) for v in self.closures[-1][2])))
            self.passing_close(seg)
            return
        _, best, _, maha, dist, sim, frame_new, frame_old = passing[0]
        node, kind, what, revisit = self.place_of(seg, prev_node)
        self.decisions.append(_revisited(Decision(
            seg, node, cand, best, maha, sim, float("nan"), False, kind,
            "; ".join(refusals) + what, distance_m=dist, **_candidate_numbers(scored),
            frame_new=int(frame_new), frame_old=int(frame_old)), revisit))
        self.passing_close(seg)

    def place_of(self, seg: int, prev_node: int) -> tuple[int, DecisionKind, str, _Revisit | None]:
        """The node of a segment no loop closure took in, its decision's kind, the end of its reason and, for a
        revisit by geometry, its numbers: the place just left where the segment stands on its spot
        (:meth:`same_spot`), else an older place whose ground it drove again (:meth:`revisit`), else a new place."""
        if spot := self.same_spot(seg):
            self.add_visit(seg, prev_node)
            return prev_node, DecisionKind.STAY, f"; {spot}: a further visit of the place just left", None
        if (revisit := self.revisit(seg, prev_node)) is not None:
            self.add_visit(seg, revisit.node)
            self.add_edge(prev_node, revisit.node, EdgeKind.LOOP)
            self.loop_count += 1
            self.invalidate()
            return revisit.node, DecisionKind.REVISIT, (
                f"; fused with node {revisit.node} by geometry: {revisit.share:.0%} of its frames lie within "
                f"{self.conf.revisit_radius_m:.2f} m of the place's in the map, known to σ ≤ "
                f"{self.conf.revisit_max_sigma_m:.2f} m through the odometry and the loops closed"), revisit
        return self.new_place(seg, prev_node), DecisionKind.NEW, "; new place", None

    def revisit(self, seg: int, prev_node: int) -> _Revisit | None:
        """The older place (not the one just left) whose ground segment ``seg`` drove again, where the views
        could not say so (a forward camera facing the other way): at least ``same_path_share`` of its frames lie
        within ``revisit_radius_m`` of that place's frames (those of its most recent visits) in the map, each pair
        known relative to each other to ``revisit_max_sigma_m`` (1 σ, worst direction) through the odometry and
        the loops closed (:class:`LinkCertainty`). Where the map cannot be that sure (the odometry drifted since,
        and no loop closed near) the segment stays a new place: a wrong fusion is worse than a missed one. None
        where no place qualifies; else the place with the most such frames."""
        conf = self.conf
        if (conf.revisit_max_sigma_m is None or not conf.same_path_share > 0 or not conf.revisit_radius_m > 0
                or seg < 2):
            return None
        radius = conf.revisit_radius_m
        tree, indexed = self.tree()  # each place's most recent visits: the cost stays flat over many laps
        if not len(indexed):
            return None
        around = self.seg_extent_m[seg] + float(self.seg_extent_m[indexed].max()) + radius
        older = indexed[np.asarray(tree.query_ball_point(self.var_pose[seg, :2], around), dtype=np.int64)]
        older = older[self.var_node[older] != prev_node]
        reach = self.seg_extent_m[older] + self.seg_extent_m[seg] + radius
        older = older[np.linalg.norm(self.var_pose[older, :2] - self.var_pose[seg, :2], axis=1) <= reach]
        if not len(older):
            return None
        frames = np.arange(int(self.inp.seg_start[seg]), int(self.inp.seg_end[seg]) + 1)
        old_frames = [np.arange(int(self.inp.seg_start[t]), int(self.inp.seg_end[t]) + 1) for t in older.tolist()]
        old_xy = np.vstack([self.frame_in_map(int(t), f)[:, :2] for t, f in zip(older.tolist(), old_frames,
                                                                                  strict=True)])
        old_frame = np.concatenate(old_frames)
        old_seg = np.repeat(older, [len(f) for f in old_frames])
        old_node = self.var_node[old_seg]
        dist, near = cKDTree(old_xy).query(self.frame_in_map(seg, frames)[:, :2], distance_upper_bound=radius)
        on = np.flatnonzero(dist <= radius)
        if len(on) < conf.same_path_share * len(frames):
            return None
        certainty = self.loop_certainty()
        known = on[certainty.within(old_frame[near[on]], frames[on], conf.revisit_max_sigma_m)]
        if len(known) < conf.same_path_share * len(frames):
            return None
        nodes, counts = np.unique(old_node[near[known]], return_counts=True)
        best = int(np.argmax(counts))
        if counts[best] < conf.same_path_share * len(frames):
            return None
        node = int(nodes[best])
        mine = known[old_node[near[known]] == node]
        pick = int(mine[np.argmin(dist[mine])])  # the pair the map puts closest: the decision's frames
        frame_new, frame_old = int(frames[pick]), int(old_frame[near[pick]])
        offset = relative(self.frame_in_map(int(old_seg[near[pick]]), np.array([frame_old]))[0],
                          self.frame_in_map(seg, np.array([frame_new]))[0])
        similarity = float(self.desc[frame_new].astype(np.float64) @ self.desc[frame_old].astype(np.float64))
        return _Revisit(node, float(counts[best]) / len(frames), float(dist[pick]), similarity, frame_new, frame_old,
                        (float(offset[0]), float(offset[1]), float(offset[2])))

    def same_spot(self, seg: int) -> str:
        """Why ``seg`` stands where the previous segment stood ("" where it does not), in the raw odometry: their
        representative frames lie within ``same_place_m``, the odometry between them known to half that (1 σ,
        worst direction); or at least ``same_path_share`` of its frames lie so near frames of the previous
        segment (:meth:`share_on_path`). The robot went on into the place, turned and came back past that spot
        or over that ground facing the other way (or turned where it stood): a forward camera saw the place's
        other side, and the odometry over those few metres says it is one place, where over a longer or noisier
        way the spot could be the neighbouring room's."""
        conf = self.conf
        if seg == 0 or not conf.same_place_m > 0:
            return ""
        a, b = int(self.rep[seg - 1]), int(self.rep[seg])
        apart = float(np.linalg.norm(self.raw[b, :2] - self.raw[a, :2]))
        if apart < conf.same_place_m and (sigma := math.sqrt(float(np.linalg.eigvalsh(
                self.drift_cov(min(a, b), max(a, b))[:2, :2]).max()))) <= conf.same_place_m / 2:
            return f"on the spot the last segment stood ({apart:.2f} m from it, σ {sigma:.2f} m)"
        if conf.same_path_share > 0 and (share := self.share_on_path(seg)) >= conf.same_path_share:
            return f"on the last segment's path ({share:.0%} of its frames within {conf.same_place_m:.2f} m of it)"
        return ""

    def share_on_path(self, seg: int) -> float:
        """The share of segment ``seg``'s frames that lie within ``same_place_m`` of a frame of the previous
        segment in the raw odometry, the odometry between the two known to half that (1 σ, worst direction)."""
        start, end, radius = self.inp.seg_start, self.inp.seg_end, self.conf.same_place_m
        first = int(start[seg - 1])
        frames = np.arange(int(start[seg]), int(end[seg]) + 1)
        dist, near = cKDTree(self.raw[first:int(end[seg - 1]) + 1, :2]).query(self.raw[frames, :2],
                                                                               distance_upper_bound=radius)
        on = dist <= radius
        if not on.any():
            return 0.0
        known = largest_position_variance(self.drift_covs(first + near[on], frames[on])) <= (radius / 2) ** 2
        return float(np.count_nonzero(known)) / len(frames)

    def loop_certainty(self) -> LinkCertainty:
        """How well two frames are known relative to each other through the odometry and the loops closed so far
        (rebuilt when a loop closes): what revisits by geometry and the edges of the finished map rest on."""
        if self._certainty is None or self._certainty[0] != len(self.closures):
            loops = np.array([(new, old) for new, old, _ in self.closures], dtype=np.int64).reshape(-1, 2)
            self._certainty = (len(self.closures), LinkCertainty(self.drift_covs, loops, self.conf.loop_sigma_m**2))
        return self._certainty[1]

    def new_place(self, seg: int, prev_node: int) -> int:
        """A new node for ``seg``, linked to the place before it and rewired onto the edges it lies near."""
        node = self.new_node(seg)
        self.add_edge(prev_node, node, EdgeKind.SEQUENTIAL)
        self.rewire(node, self.conf.rewire_distance_m)
        return node

    def new_node(self, seg: int) -> int:
        node = len(self.node_members)
        self.node_members.append([seg])
        self.node_desc.append(self.desc[self.keyframes[seg]])
        self.node_desc_frame.append(self.keyframes[seg])
        self.join(seg, node)
        self.checked_xy[node] = self.var_pose[seg, :2]
        self.invalidate()
        return node

    def close_loop(self, seg: int, node: int, var: int, frame_new: int, frame_old: int,
                   prev_node: int, fuse: bool = True) -> LoopResidual | None:
        """Fuse segment ``seg`` into ``node`` (or, not ``fuse``, make it a new place tied to ``node``, or a
        further visit of the place just left where it stands on that place's spot, :meth:`same_spot`) and
        constrain it to the visit seen in ``frame_old``.

        The loop factor is added and the graph optimised first; if the optimised graph still
        gives the factor less robust weight than ``min_loop_weight`` (odometry and the other loops
        disagree with it), the factor is taken out again, the poses are put back and nothing is
        fused — the rejected factor's residual is returned. ``None`` means the closure stands.
        """
        conf = self.conf
        member = self.visit_of(node, frame_old)
        if self.gt_mode and self.frame_evidence:  # the frame gate placed the pair; ground truth says where
            rel = relative(self.raw[self.rep[member]], self.raw[self.rep[seg]])
        else:
            rel = self.loop_measurement(seg, member, frame_new, frame_old)
        cov = (np.diag([conf.loop_sigma_m**2, conf.loop_sigma_m**2, conf.loop_sigma_rad**2])
               + self.rel_cov(min(self.rep[member], frame_old), max(self.rep[member], frame_old))
               + self.rel_cov(min(self.rep[seg], frame_new), max(self.rep[seg], frame_new)))
        window = np.arange(max(0, seg - conf.window_segments + 1), seg + 1)
        moved_rows = window if conf.solver is Solver.WINDOW else np.arange(self.n_vars)
        self.pg.update()  # the new segment's variable joins the graph at its predicted pose
        saved = {int(k): self.pg.pose(int(k)) for k in moved_rows}
        fid = self.pg.add_loop(member, seg, rel, cov)
        self.pg.update(free=window)
        check = self.pg.loop_weight(fid)
        if check.weight < conf.min_loop_weight:
            self.pg.remove_loop(fid, restore=saved)
            return check
        stays = not fuse and bool(self.same_spot(seg))  # tied, and a further visit of the place just left
        if fuse:
            self.add_visit(seg, node)
            self.add_edge(prev_node, node, EdgeKind.LOOP)
        elif stays:
            self.add_visit(seg, prev_node)
        else:
            self.add_edge(prev_node, self.new_node(seg), EdgeKind.SEQUENTIAL)
        self.loop_count += 1
        self.move(moved_rows, np.array([self.pg.pose(int(k)) for k in moved_rows]))
        if not self.gt_mode:  # now known through the visit it matched, as well as through odometry
            rot = pose_rotation(float(self.var_pose[member, 2]))
            via_loop = self.var_cov[member] + rot @ cov @ rot.T
            if np.trace(via_loop) < np.trace(self.var_cov[seg]):
                self.var_cov[seg] = via_loop
        self.invalidate()
        loop_nodes = np.unique(self.var_node[moved_rows[moved_rows >= min(var, member)]])
        moved = np.linalg.norm(self.node_poses[loop_nodes, :2] - self.checked_xy[loop_nodes], axis=1)
        for other in loop_nodes[(moved > _REWIRE_MOVE_M) & (loop_nodes != node)].tolist():
            self.checked_xy[other] = self.node_poses[other, :2]
            self.rewire(other, conf.rewire_distance_loop_m)
        if not fuse and not stays:
            place = int(self.var_node[seg])
            self.checked_xy[place] = self.node_poses[place, :2]
            self.rewire(place, conf.rewire_distance_m)
        return None

    def add_visit(self, seg: int, node: int) -> None:
        """Segment ``seg`` becomes a further visit of ``node``: its keyframes join the node's views."""
        self.node_members[node].append(seg)
        self.node_desc[node] = np.vstack([self.node_desc[node], self.desc[self.keyframes[seg]]])
        self.node_desc_frame[node] = np.concatenate([self.node_desc_frame[node], self.keyframes[seg]])
        self.join(seg, node)

    def fuses(self, seg: int, node: int) -> bool:
        """Whether a closure of ``seg`` with ``node`` fuses them: they look alike as wholes
        (:meth:`MapState.place_similarity` at least ``fuse_min_place_similarity``), not only where they meet."""
        threshold = self.conf.fuse_min_place_similarity
        return threshold is None or self.place_similarity(seg, node) >= threshold

    def tie_note(self, seg: int, node: int, fuse: bool, just_left: bool = False) -> str:
        """What the reason says of a closure that tied rather than fused."""
        if fuse:
            return ""
        spot = self.same_spot(seg)
        if just_left and spot:  # back round a loop onto the spot it left from
            return f"; tied, not fused: {spot}, a further visit of the place just left"
        if just_left:  # the segment came back to it and, past the loop, leaves it again
            return "; tied, not fused: the place just left, which this segment leaves again, a new place"
        place = f"{spot}: a further visit of the place just left" if spot else "a new place"
        return (f"; tied, not fused: the places look alike as wholes at {self.place_similarity(seg, node):.3f} < "
                f"{self.conf.fuse_min_place_similarity:.3f}, {place}")

    def visit_of(self, node: int, frame: int) -> int:
        """The segment of ``node`` whose visit holds ``frame``, else (a view measured from a frame just
        outside the place) the one whose representative the robot passed nearest in travel."""
        members = self.node_members[node]
        for m in members:
            if self.inp.seg_start[m] <= frame <= self.inp.seg_end[m]:
                return m
        return min(members, key=lambda m: abs(float(self.path_m[self.rep[m]] - self.path_m[frame])))

    def passing_close(self, seg: int) -> None:
        """Link the segment's place to existing places its frames pass within ``passing_close_m`` of."""
        conf = self.conf
        if conf.passing_close_m <= 0 or self.n_vars < 2:
            return
        frames = np.arange(int(self.inp.seg_start[seg]), int(self.inp.seg_end[seg]) + 1)
        xy = self.frame_in_map(seg, frames)[:, :2]
        here = int(self.var_node[seg])
        previous = int(self.var_node[seg - 1]) if seg > 0 else -1
        tree, indexed = self.tree()
        near = tree.query_ball_point(xy, conf.passing_close_m)
        found = [np.asarray(r, dtype=np.int64) for r in near if len(r)]
        if not found:
            return
        nodes = np.unique(self.var_node[indexed[np.unique(np.concatenate(found))]])
        for node in nodes[(nodes != here) & (nodes != previous) & (nodes >= 0)].tolist():
            self.add_edge(here, node, EdgeKind.PROXIMITY)

    # -- the result -------------------------------------------------------------------------------
    def link_certainty(self) -> tuple[LinkCertainty | None, float]:
        """What an edge resting on an approach needs (:func:`traversal_paths`): how well two frames are known
        relative to each other, through the odometry and the loops closed, and the largest σ allowed."""
        limit = self.conf.link_max_sigma_m
        if limit is None or self.gt_mode:
            return None, math.inf
        return self.loop_certainty(), limit

    def finish(self) -> BuildResult:
        inp = self.inp
        raw_seg = self.raw[self.rep].copy()
        self.pg.optimise()
        solved, hang_frames, hang_poses = self.final_solve()
        self.var_pose[: self.n_vars] = hang_poses[np.searchsorted(hang_frames, self.rep[: self.n_vars])]
        self.refresh_all_nodes()
        k = len(self.node_members)
        pose = self.node_poses[:k].copy()
        cov = self.pg.joint_world_covariances([members[-1] for members in self.node_members]).reshape(k, 3, 3)
        n_frames = len(self.raw)
        gt = np.full((n_frames, 3), np.nan) if inp.gt is None else np.asarray(inp.gt, dtype=np.float64)
        gt_xy = np.array([np.nanmean(gt[self.rep[m], :2], axis=0) if np.isfinite(gt[self.rep[m], :2]).any()
                          else np.full(2, np.nan) for m in self.node_members]).reshape(k, 2)
        frames = np.arange(n_frames)
        frame_seg = self.segment_of(frames)
        inside = (frames >= np.asarray(inp.seg_start)[frame_seg]) & (frames <= np.asarray(inp.seg_end)[frame_seg])
        frame_node = np.where(inside, self.var_node[frame_seg], -1)  # -1: a frame no segment covers
        room, category = _majority_labels(frame_node, k, inp.room, inp.category)
        keyframes = tuple(tuple(int(f) for f in np.sort(self.node_desc_frame[n])) for n in range(k))
        names = list(inp.image_name)
        images = tuple(tuple(names[f] for f in kf) if names else () for kf in keyframes)
        if not names:
            images = tuple(("",) * len(kf) for kf in keyframes)
        desc_frame = np.concatenate(self.node_desc_frame) if k else np.zeros(0, np.int64)
        desc_node = np.concatenate([np.full(len(f), n) for n, f in enumerate(self.node_desc_frame)])
        opt = _hang_frames(self.raw, hang_frames, hang_poses)
        frame_rep = np.where(frame_seg >= 0, self.rep[np.maximum(frame_seg, 0)], -1)
        edges, paths = traversal_paths(self.edges, self.var_node[: self.n_vars], self.rep[: self.n_vars],
                                       frame_node, frame_rep, opt, pose, self.conf.passing_close_m,
                                       *self.link_certainty())
        edge_keys = sorted(edges, key=lambda e: (e[1], e[0]))
        eu = np.array([e[0] for e in edge_keys], dtype=np.int64)
        ev = np.array([e[1] for e in edge_keys], dtype=np.int64)
        edge_path = tuple(paths[e] for e in edge_keys)
        length = np.linalg.norm(pose[eu, :2] - pose[ev, :2], axis=1) if len(eu) else np.zeros(0)
        graph = Graph(
            node_id=np.arange(k), pose=pose, cov=cov, keyframes=keyframes, keyframe_images=images,
            segments=tuple(tuple(m) for m in self.node_members), gt_xy=gt_xy, room=room, category=category,
            edge_u=eu, edge_v=ev, edge_kind=tuple(edges[e] for e in edge_keys), edge_length_m=length,
            descriptors=self.desc[desc_frame], descriptor_node=desc_node, descriptor_frame=desc_frame,
            pose_frame=inp.pose_frame, sequence=inp.sequence, edge_path=edge_path,
        )
        trajectory = Trajectory(np.arange(n_frames), self.raw.copy(), opt, gt, frame_node)
        weights = np.array([r.weight for r in solved.loop_residuals()])
        return BuildResult(graph, self.decisions, trajectory, self.var_node.copy(), raw_seg,
                           self.var_pose.copy(), weights, self.loop_count)

    def final_solve(self) -> tuple[PoseGraph, np.ndarray, np.ndarray]:
        """The whole map's final pose graph, solved, and the frames (sorted) whose solved poses it holds: the
        representatives, and with ``pair_loop_sigma_m`` the frames the closures matched.

        Online, a segment's variable stands at its representative, and a loop factor carries the raw odometry
        within both segments from each representative to the frame its pair matched: metres of it, turns
        included, that the odometry factor between the representatives carries too, so the factor is only as
        good as that chain (its error is median 0.16 m against the views' 0.09 m on the part-A renders). The
        final solve instead puts variables at the representatives and at every matched frame, in time order,
        joined by the odometry at the recording's own noise level, and ties each loop between its own two
        frames at ``pair_loop_sigma_m`` / ``pair_loop_sigma_rad``: the views' own error, and in heading the
        camera's jitter about the base's motion, which the odometry measures. Where that solve gives
        a loop less robust weight than ``min_loop_weight`` (the odometry drifted more than its noise model allows:
        in the loop-rich Saarbrücken seq2 renders, closures each right to 0.17 m sit 2 σ off), and with
        ground-truth poses or ``null``, the map keeps the online graph, batch-solved."""
        n, conf = self.n_vars, self.conf
        online = self.pg, self.rep[:n].copy(), self.pg.poses(list(range(n)))
        if conf.pair_loop_sigma_m is None or self.gt_mode or self.dr is None or not self.closures:
            return online
        matched = np.array([frame for closure in self.closures for frame in closure[:2]], dtype=np.int64)
        frames = np.unique(np.concatenate([self.rep[:n], matched]))
        solved = PoseGraph(kernel=conf.robust_kernel, kernel_k=conf.robust_k, solver=Solver.LM)
        for frame, seg in zip(frames.tolist(), self.segment_of(frames).tolist(), strict=True):  # from online
            solved.add_pose(frame, self.frame_in_map(seg, np.array([frame]))[0])
        # the dead reckoning's variance floor: the wheel model gives a short straight step no sideways variance
        covs = self.drift_covs(frames[:-1], frames[1:]) + np.diag(MotionNoise().floor)
        for a, b, cov in zip(frames[:-1].tolist(), frames[1:].tolist(), covs, strict=True):
            solved.add_odometry(a, b, relative(self.raw[a], self.raw[b]), cov)
        loop_cov = np.diag([conf.pair_loop_sigma_m**2, conf.pair_loop_sigma_m**2, conf.pair_loop_sigma_rad**2])
        for frame_new, frame_old, seen in self.closures:
            solved.add_loop(frame_old, frame_new, np.asarray(seen, dtype=np.float64), loop_cov)
        solved.optimise()
        if any(r.weight < conf.min_loop_weight for r in solved.loop_residuals()):  # it undoes a closure kept online
            return online
        return solved, frames, solved.poses(frames)


@dataclasses.dataclass(frozen=True)
class _Revisit:
    """An older place a segment drove again, by geometry (:meth:`_Builder.revisit`)."""

    node: int
    share: float  # of the segment's frames on the place's, known so
    distance_m: float  # between the pair below in the map
    similarity: float  # the cosine of their descriptors (low: mostly the other way)
    frame_new: int  # the pair the map puts closest: a frame of the segment ...
    frame_old: int  # ... and one of the place's
    offset: tuple[float, float, float]  # frame_new seen from frame_old in the map (x forward, y left, turn)


def _revisited(decision: Decision, revisit: _Revisit | None) -> Decision:
    """``decision`` as an accepted fusion by geometry where ``revisit`` says the segment drove an older place
    again (its frame pair judged like any loop closure's), else unchanged."""
    if revisit is None:
        return decision
    return dataclasses.replace(decision, accepted=True, best_candidate=revisit.node, distance_m=revisit.distance_m,
                               visual_similarity=revisit.similarity, mahalanobis=float("nan"), margin=float("nan"),
                               frame_new=revisit.frame_new, frame_old=revisit.frame_old, loop_offset=revisit.offset)


def _candidate_numbers(scored: list[Scored]) -> dict[str, tuple[float, ...]]:
    """The per-candidate numbers a decision records: Mahalanobis distance, similarity, combined score."""
    return dict(candidate_mahalanobis=tuple(row[3] for row in scored),
                candidate_similarity=tuple(row[5] for row in scored), candidate_score=tuple(row[0] for row in scored))


def _majority_labels(frame_node: np.ndarray, k: int, room: Sequence[str | None],
                     category: Sequence[str | None]) -> tuple[tuple[str | None, ...], tuple[str | None, ...]]:
    """Majority ground-truth room instance over each node's frames, and that room's category."""
    if not len(room):
        return (None,) * k, (None,) * k
    counts: list[dict[str, int]] = [{} for _ in range(k)]
    cat_of: dict[str, str | None] = {}
    for node, r, c in zip(frame_node.tolist(), room, category if len(category) else [None] * len(room),
                          strict=True):
        if node < 0 or r is None:
            continue
        counts[node][r] = counts[node].get(r, 0) + 1
        cat_of.setdefault(r, c)
    rooms = tuple(max(sorted(c), key=c.__getitem__) if c else None for c in counts)
    return rooms, tuple(cat_of.get(r) if r is not None else None for r in rooms)


def _hang_frames(raw: np.ndarray, keys: np.ndarray, key_pose: np.ndarray) -> np.ndarray:
    """Per-frame optimised poses (N, 3): raw poses moved by a correction interpolated between the solved frames.

    Each solved frame ``keys`` (the representatives, and in a final solve the frames the loops matched) defines
    the rigid correction C = opt ∘ raw⁻¹ (rotation dθ, translation t) that moves it from the raw to the optimised
    pose ``key_pose``; frames between two take the linear blend of their corrections, frames outside the nearest.
    """
    dtheta = np.unwrap(wrap_angle(key_pose[:, 2] - raw[keys, 2]))  # (K,)
    c, s = np.cos(dtheta), np.sin(dtheta)
    rx, ry = raw[keys, 0], raw[keys, 1]
    tx = key_pose[:, 0] - (c * rx - s * ry)
    ty = key_pose[:, 1] - (s * rx + c * ry)
    frames = np.arange(len(raw))
    order = np.argsort(keys, kind="stable")
    keys_sorted = keys[order].astype(float)
    th = np.interp(frames, keys_sorted, dtheta[order])
    tx_f, ty_f = np.interp(frames, keys_sorted, tx[order]), np.interp(frames, keys_sorted, ty[order])
    cf, sf = np.cos(th), np.sin(th)
    x = cf * raw[:, 0] - sf * raw[:, 1] + tx_f
    y = sf * raw[:, 0] + cf * raw[:, 1] + ty_f
    return np.column_stack([x, y, np.asarray(wrap_angle(raw[:, 2] + th))])


def build_graph(inputs: GraphInputs, config: GraphConfig, progress: ProgressFn | None = None) -> BuildResult:
    """Build the topological map of one recording online over its segments.

    With odometry poses and ``calibrate_odometry``, a map with at least ``calibration_min_loops`` (with
    views measuring the loops, ``calibration_min_view_loops``)
    closures is built a second time from odometry corrected by the systematic error those closures
    reveal (:mod:`vtslam_cli.core.mapping.graph_build.calibration`); the result keeps the raw
    odometry as its raw poses.

    Args:
        inputs: poses, descriptors and segments of the recording (see :class:`GraphInputs`).
        config: the ``graph`` configuration.
        progress: called as ``progress(done_segments, total_segments)``.
    Returns:
        The graph (poses in ``inputs.pose_frame``), one decision per segment and the trajectory.
    """
    if inputs.pose_frame not in (PoseFrame.ODOMETRY, PoseFrame.GT):
        raise ShapeError(f"build_graph needs odometry or gt poses, got {inputs.pose_frame.value}")
    report = progress or no_progress
    first, builder = _build_once(inputs, config, report)
    calibration, note = _calibration(inputs, config, builder)
    if calibration is None:
        return dataclasses.replace(first, calibration_note=note)
    fixed = dataclasses.replace(inputs, poses=apply_calibration(inputs.poses, calibration),
                                odometry_systematic_cov=_left_after(calibration, builder.wheel_drift))
    second, _ = _build_once(fixed, config, report, " (odometry calibrated)")
    needed = _calibration_support(inputs, config)
    if second.loop_closures < needed:  # the closures it came from are gone
        return dataclasses.replace(first, calibration_note=(
            f"dropped: {_correction(calibration)} fitted, but the map rebuilt with them closed {second.loop_closures} "
            f"loop(s), {needed} needed"))
    raw = np.asarray(inputs.poses, dtype=np.float64)
    return dataclasses.replace(second, trajectory=dataclasses.replace(second.trajectory, odom=raw.copy()),
                               segment_pose_raw=raw[np.asarray(inputs.seg_representative)].copy(),
                               calibration=calibration.as_tuple(), calibration_note=note)


def _build_once(inputs: GraphInputs, config: GraphConfig, report: ProgressFn, note: str = ""
                ) -> tuple[BuildResult, _Builder]:
    """One online pass over the segments: its result, and the builder that holds its accepted closures."""
    builder = _Builder(inputs, config)
    total = len(inputs.seg_start)
    every = max(1, total // 200)
    for seg in range(total):
        builder.step(seg)
        if (seg + 1) % every == 0 or seg + 1 == total:
            report(seg + 1, total, f"{len(builder.node_members)} places, {builder.loop_count} loops{note}")
    return builder.finish(), builder


def _left_after(calibration: Calibration, drift: WheelDrift | None) -> np.ndarray | None:
    """(3, 3) the systematic errors the corrected odometry keeps: the wheel scale's as before (no closure
    tells it), the base and curvature as far as the closures did not fix them; None without a wheel model."""
    if drift is None:
        return None
    left = drift.systematic_cov.copy()
    left[1:, 1:] = residual_covariance(calibration, (drift.noise.base_sd, drift.noise.curvature_sd_rad_m))
    left[0, 1:] = left[1:, 0] = 0.0
    return left


def _calibration_support(inputs: GraphInputs, config: GraphConfig) -> int:
    """The closures a calibration needs: fewer when views measure each loop's offset."""
    return config.calibration_min_loops if inputs.view_pose is None else config.calibration_min_view_loops


def _correction(calibration: Calibration) -> str:
    """The correction in words: what re-integrating the odometry with it does to each step's turn."""
    return (f"turns × {1.0 + calibration.base:.3f} and {calibration.curvature_rad_m:+.4f} rad of heading per metre"
            " driven")


def _calibration(inputs: GraphInputs, config: GraphConfig, builder: _Builder) -> tuple[Calibration | None, str]:
    """The systematic odometry error the builder's closures reveal, or None (ground truth, too few, or
    implausible), and what was decided (:attr:`BuildResult.calibration_note`).

    Where the odometry's noise level is known (views), each closure's misfit is also weighed by the white
    noise of the odometry between its frames (:meth:`MapState.white_drift_cov`)."""
    closures = builder.closures
    needed = _calibration_support(inputs, config)
    if inputs.pose_frame is not PoseFrame.ODOMETRY or not config.calibrate_odometry:
        return None, ""
    if len(closures) < needed:
        return None, f"not fitted: {len(closures)} loop(s) closed, {needed} needed"
    pairs = np.array([(new, old) for new, old, _ in closures], dtype=np.int64)
    seen = np.array([offset for *_, offset in closures]).reshape(-1, 3)
    white = None if config.view_odometry_noise is None else np.array(
        [builder.white_drift_cov(old, new) for new, old in pairs.tolist()]).reshape(-1, 3, 3)
    fit = fit_calibration(inputs.poses, pairs, seen, config.calibration_prior, *config.calibration_sigma, white)
    if np.any(np.abs(fit.as_tuple()) > np.asarray(config.calibration_max)):
        return None, f"refused: {_correction(fit)} from {len(closures)} loop(s), beyond graph.calibration_max"
    return fit, f"applied: {_correction(fit)} from {len(closures)} loop(s)"
