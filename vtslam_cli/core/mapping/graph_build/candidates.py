"""Loop-closure candidates of the online step: which places a new segment may close with, how alike they
look, and which of them the chosen one could be confused with.

:class:`CandidateSearch` extends the map under construction (through
:class:`~vtslam_cli.core.mapping.graph_build.pair_measurement.PairMeasurement`, whose frame pairs frame
evidence hands its options to) with the gate, the keyframe and frame-level scoring and the rivals; the
decision on the chosen candidate is :mod:`vtslam_cli.core.mapping.graph_build.builder`'s.
"""

from __future__ import annotations

import math

import numpy as np

from vtslam_cli.core.geometry import wrap_angle
from vtslam_cli.core.mapping.graph_build.pair_measurement import PairMeasurement


def visual_similarity(query: np.ndarray, place: np.ndarray) -> tuple[float, int, int]:
    """How alike two places look: mean over the query keyframes of their best cosine match.

    Args:
        query: (k, D) L2-normalised keyframe descriptors of the new place.
        place: (m, D) L2-normalised keyframe descriptors of an existing place.
    Returns:
        (similarity in [−1, 1], row of the best-matching query keyframe, row of its match in ``place``).
    """
    sims = query @ place.T  # (k, m)
    best_per_query = sims.max(axis=1)
    i, j = np.unravel_index(int(np.argmax(sims)), sims.shape)
    return float(best_per_query.mean()), int(i), int(j)


def combined_score(dist: np.ndarray | float, similarity: np.ndarray | float, dtheta_rad: np.ndarray | float,
                   position_scale_m: float = 1.0) -> np.ndarray | float:
    """The thesis's ranking (eq. 3–5): w = 0.5 (1 − Δθ/π), score = (1 − w)·distance + w·(1 − similarity).

    ``dtheta_rad`` is wrapped into [0, π] first, so headings of 179° and −179° differ by 2°.
    """
    dtheta = np.abs(wrap_angle(np.asarray(dtheta_rad, dtype=float)))  # in [0, π]
    w = 0.5 * (1.0 - dtheta / np.pi)
    score = (1.0 - w) * (np.asarray(dist, float) / position_scale_m) + w * (1.0 - np.asarray(similarity, float))
    return float(score) if np.ndim(score) == 0 else score


#: one scored candidate: combined score, node, its variable, Mahalanobis distance, distance (m),
#: similarity, and the frames (new, old) of its best-matching pair
Scored = tuple[float, int, int, float, float, float, int, int]

#: a candidate place is compared on this many of its most recent keyframes (all are kept in the
#: map); bounds the cost of a comparison for places visited very often.
_MATCH_KEYFRAMES = 30


class CandidateSearch(PairMeasurement):
    """The candidates of one loop-closure attempt, scored, and their rivals."""

    def sequence_similarity(self, query: np.ndarray, other: np.ndarray) -> np.ndarray:
        """SeqSLAM-style similarity (Q, E): mean cosine of the frames around each pair, stepped together.

        Frames ``query[i] + k·stride`` and ``other[j] + k·stride`` are compared for the
        ``sequence_frames`` offsets k centred on 0 (clipped to the recording), so a pair scores high
        only when the views before and after it agree as well.
        """
        conf = self.conf
        half = conf.sequence_frames // 2
        n = len(self.desc)
        total = np.zeros((len(query), len(other)))
        for k in range(-half, half + 1):
            qa = np.clip(query + k * conf.sequence_stride_frames, 0, n - 1)
            ob = np.clip(other + k * conf.sequence_stride_frames, 0, n - 1)
            total += self.desc[qa] @ self.desc[ob].T
        return total / (2 * half + 1)

    def gate_radius_m(self, seg: int, gt_radius_m: float) -> float:
        """Search radius (m) around ``seg``: ``gt_radius_m`` with ground-truth poses, else the chi-square
        gate on its own and the largest node position variance plus the place spread, capped."""
        conf = self.conf
        if self.gt_mode:
            return gt_radius_m
        own = float(np.linalg.eigvalsh(self.var_cov[seg][:2, :2]).max())
        return min(conf.max_gate_radius_m,
                   math.sqrt(conf.gate_chi2 * (own + self.max_var_xy + conf.place_sigma_m**2)))

    def candidates(self, seg: int, exclude: set[int]) -> list[tuple[int, int, float, float]]:
        """Gated candidates: (node, best member variable, Mahalanobis distance or NaN, distance_m)."""
        conf = self.conf
        p = self.var_pose[seg]
        radius = self.gate_radius_m(seg, conf.fusion_distance_m)
        tree, indexed = self.tree()
        rows = indexed[np.asarray(tree.query_ball_point(p[:2], radius), dtype=np.int64)]
        nodes = self.var_node[rows]
        away_m = self.path_m[self.inp.seg_start[seg]] - self.path_m[np.asarray(self.inp.seg_end)[rows]]
        keep = (rows != seg) & (nodes >= 0) & ~np.isin(nodes, list(exclude)) & (away_m >= conf.min_revisit_path_m)
        rows, nodes = rows[keep], nodes[keep]
        e = self.var_pose[rows, :2] - p[:2]  # (M, 2)
        dist = np.hypot(e[:, 0], e[:, 1])
        if self.gt_mode:
            keep = dist <= conf.fusion_distance_m
            key, maha = dist, np.full(len(rows), np.nan)
        else:
            cov = self.gate_covariance(seg, rows)
            det = cov[:, 0, 0] * cov[:, 1, 1] - cov[:, 0, 1] * cov[:, 1, 0]
            ex, ey = e[:, 0], e[:, 1]
            d2 = (cov[:, 1, 1] * ex**2 - 2 * cov[:, 0, 1] * ex * ey + cov[:, 0, 0] * ey**2) / det
            keep = d2 <= conf.gate_chi2
            key, maha = d2, np.sqrt(np.maximum(d2, 0.0))
        rows, nodes, key, maha, dist = rows[keep], nodes[keep], key[keep], maha[keep], dist[keep]
        order = np.lexsort((key, nodes))  # per node, the closest member variable first
        first = np.ones(len(order), dtype=bool)
        first[1:] = nodes[order][1:] != nodes[order][:-1]
        pick = order[first]
        return [(int(nodes[i]), int(rows[i]), float(maha[i]), float(dist[i])) for i in pick]

    def gate_covariance(self, seg: int, rows: np.ndarray) -> np.ndarray:
        """Covariance (M, 2, 2) of the position difference between segment ``seg`` and variables ``rows``.

        Two upper bounds on the true relative covariance, whichever is tighter: the sum of both
        marginals (ignores that they are positively correlated — loose for a place seen shortly
        before), and the odometry chain between the two visits (ignores the closures in between —
        loose for a place seen long ago). The spread of one place's visits is added to both.
        """
        spread = self.conf.place_sigma_m**2 * np.eye(2)
        summed = self.var_cov[seg][None, :2, :2] + self.var_cov[rows, :2, :2]
        if self.dr is None or not len(rows):
            return summed + spread
        chain = self.dr.relative_covariance(self.rep[rows], np.full(len(rows), self.rep[seg]))[:, :2, :2]
        c, s_ = np.cos(self.var_pose[rows, 2]), np.sin(self.var_pose[rows, 2])
        rot = np.stack([np.stack([c, -s_], axis=1), np.stack([s_, c], axis=1)], axis=1)  # (M, 2, 2) map ← frame
        chain = rot @ chain @ np.transpose(rot, (0, 2, 1))
        tighter = np.trace(chain, axis1=1, axis2=2) < np.trace(summed, axis1=1, axis2=2)
        return np.where(tighter[:, None, None], chain, summed) + spread

    def score(self, seg: int, query: np.ndarray, found: list[tuple[int, int, float, float]]) -> list[Scored]:
        """Visual similarity and combined score of each gated candidate, best score first.

        Rows: (score, node, member variable, Mahalanobis, distance_m, similarity, best-matching
        frame of the new place, its match in the candidate). All candidates are compared in one
        matrix product, each on its ``_MATCH_KEYFRAMES`` most recent keyframes.
        """
        if not found:
            return []
        desc = [self.node_desc[node][-_MATCH_KEYFRAMES:] for node, *_ in found]
        frames = [self.node_desc_frame[node][-_MATCH_KEYFRAMES:] for node, *_ in found]
        starts = np.cumsum([0] + [len(d) for d in desc[:-1]])
        sims = query @ np.vstack(desc).T  # (k, M) over every candidate's keyframes
        best_per_query = np.maximum.reduceat(sims, starts, axis=1)  # (k, C)
        similarity = best_per_query.mean(axis=0)  # (C,)
        rows_var = np.array([var for _, var, _, _ in found])
        dist = np.array([d for *_, d in found])
        score = combined_score(dist, similarity, self.var_pose[seg, 2] - self.var_pose[rows_var, 2],
                               self.conf.position_scale_m)
        kf = self.keyframes[seg]
        out = []
        for c, (node, var, maha, d) in enumerate(found):
            block = sims[:, starts[c]: starts[c] + len(desc[c])]
            i, j = np.unravel_index(int(np.argmax(block)), block.shape)
            out.append((float(score[c]), node, var, maha, d, float(similarity[c]), int(kf[i]), int(frames[c][j])))
        out.sort(key=lambda row: (row[0], row[1]))
        return out

    def frame_candidates(self, seg: int) -> list[Scored]:
        """Candidates from frame-level evidence, one row per node, in the rows of :meth:`score`.

        Every evidence frame of the new segment is compared with the evidence frames of older
        segments nearby: a pair counts when the robot travelled ``min_revisit_path_m`` between the
        two frames (the previous place too, when the robot left it and came back), the frames'
        positions pass the gate (Mahalanobis under the segments' gate covariance;
        ``evidence_gate_m`` with ground-truth poses) and their headings differ by at most
        ``evidence_max_dtheta_rad`` (a camera sees a place again only facing the same way). With
        views, a pair with the place just left counts only when the robot came back to it round a loop
        (:meth:`came_back`), not straight on past a doorway. Each node keeps its pair of highest sequence
        similarity.
        """
        conf = self.conf
        self.pair_options = {}
        query = self.evidence[seg]
        q_pose = self.frame_in_map(seg, query)  # (Q, 3)
        radius = self.gate_radius_m(seg, conf.evidence_gate_m)
        tree, indexed = self.tree()
        reach = radius + self.extent_m[seg] + float(self.extent_m[:seg].max(initial=0.0))
        rows = np.unique(indexed[np.asarray(tree.query_ball_point(self.var_pose[seg, :2], reach), dtype=np.int64)])
        rows = rows[(rows < seg) & (self.var_node[rows] >= 0)]
        if not len(rows):
            return []
        other = np.concatenate([self.evidence[t] for t in rows])  # (E,)
        other_row = np.concatenate([np.full(len(self.evidence[t]), i) for i, t in enumerate(rows)])
        o_pose = np.vstack([self.frame_in_map(int(t), self.evidence[t]) for t in rows])  # (E, 3)
        e = o_pose[None, :, :2] - q_pose[:, None, :2]  # (Q, E, 2)
        dist = np.hypot(e[..., 0], e[..., 1])
        dtheta = np.abs(wrap_angle(q_pose[:, None, 2] - o_pose[None, :, 2]))
        away = self.path_m[query][:, None] - self.path_m[other][None, :]
        ok = (away >= conf.min_revisit_path_m) & (dtheta <= conf.evidence_max_dtheta_rad)
        if self.inp.view_pose is not None:  # the place just left only by a loop (see close_by_views)
            just_left = self.var_node[rows[other_row]] == self.var_node[seg - 1]
            ok &= ~just_left[None, :] | self.came_back(query, other, away, dist, just_left)
        if self.gt_mode:
            maha = np.full(dist.shape, np.nan)
            ok &= dist <= conf.evidence_gate_m
        else:
            cov = self.gate_covariance(seg, rows)[other_row]  # (E, 2, 2)
            det = cov[:, 0, 0] * cov[:, 1, 1] - cov[:, 0, 1] * cov[:, 1, 0]
            d2 = (cov[None, :, 1, 1] * e[..., 0] ** 2 - 2 * cov[None, :, 0, 1] * e[..., 0] * e[..., 1]
                  + cov[None, :, 0, 0] * e[..., 1] ** 2) / det[None]
            ok &= d2 <= conf.gate_chi2
            maha = np.sqrt(np.maximum(d2, 0.0))
        qi, ei = np.nonzero(ok)
        if not len(qi):
            return []
        cols = np.unique(ei)
        sims = np.full(dist.shape, -np.inf)
        sims[:, cols] = self.sequence_similarity(query, other[cols])
        sim = sims[qi, ei]
        nodes = self.var_node[rows[other_row[ei]]]
        order = np.lexsort((-sim, nodes))  # per node, the most similar pair first
        first = np.ones(len(order), dtype=bool)
        first[1:] = nodes[order][1:] != nodes[order][:-1]
        out = []
        for i in order[first].tolist():
            q, o = int(qi[i]), int(ei[i])
            score = float(combined_score(dist[q, o], sim[i], dtheta[q, o], conf.position_scale_m))
            out.append((score, int(nodes[i]), int(rows[other_row[o]]), float(maha[q, o]), float(dist[q, o]),
                        float(sim[i]), int(query[q]), int(other[o])))
        out.sort(key=lambda row: (row[0], row[1]))
        if self.inp.view_pose is not None and conf.view_pairs > 1:
            self.pair_options = self.view_pair_options(query[qi], other[ei], sim, dist[qi, ei], nodes)
        return out

    def came_back(self, query: np.ndarray, other: np.ndarray, away: np.ndarray, dist: np.ndarray,
                  columns: np.ndarray) -> np.ndarray:
        """(Q, E) whether the robot went round a loop from frame ``other[e]`` (for the ``columns`` asked) to
        frame ``query[q]``, ``away`` (m) of travel after it and ``dist`` (m) from it in the map: it travelled
        at least ``return_path_ratio`` times as far as the frames lie apart, and went at least half of
        ``min_revisit_path_m`` away from the older frame on the way. Driving straight on, the robot travels
        as far as the frames lie apart; the second test holds where odometry that jitters on the spot adds
        path the robot never drove."""
        conf = self.conf
        if conf.return_path_ratio is None:
            return np.zeros(dist.shape, dtype=bool)
        out = (away > 0) & (away >= conf.return_path_ratio * dist) & columns[None, :]
        for e in np.flatnonzero(out.any(axis=0)).tolist():
            start, rows = int(other[e]), np.flatnonzero(out[:, e])
            stretch = self.raw[start: int(query[rows].max()) + 1, :2] - self.raw[start, :2]
            farthest = np.maximum.accumulate(np.hypot(stretch[:, 0], stretch[:, 1]))  # from the older frame so far
            out[rows, e] = farthest[query[rows] - start] >= conf.min_revisit_path_m / 2.0
        return out

    def nearest_alike(self, seg: int, node: int, frame_new: int, frame_old: int, sim: float) -> int:
        """The frame of ``node`` that ``frame_new`` was taken nearest to, among those that look as alike.

        A forward view fixes where the camera looked from across its line of sight, much less along
        it: down a corridor the views of a few metres look alike (on rendered COLD the best-looking
        frame of a true revisit lay 1.8–2.3 m along the track from the revisited spot). So among the
        frames of ``node``'s visits within ``pair_search_m`` of travel of ``frame_old``, facing the same
        way as ``frame_new``, whose sequence similarity to it is within ``pair_tolerance`` of ``sim``,
        the one nearest to ``frame_new`` in the map is taken: the views decide the place, the map where
        in it.
        """
        conf = self.conf
        if conf.pair_tolerance <= 0:
            return frame_old
        frame_parts, pose_parts = [], []
        for m in self.node_members[node]:
            frames = np.arange(int(self.inp.seg_start[m]), int(self.inp.seg_end[m]) + 1)
            frames = frames[(np.abs(self.path_m[frames] - self.path_m[frame_old]) <= conf.pair_search_m)
                            & (self.path_m[frame_new] - self.path_m[frames] >= conf.min_revisit_path_m)]
            frame_parts.append(frames)
            pose_parts.append(self.frame_in_map(m, frames))
        frames, pose = np.concatenate(frame_parts), np.vstack(pose_parts)
        here = self.frame_in_map(seg, np.array([frame_new]))[0]
        ok = np.abs(wrap_angle(pose[:, 2] - here[2])) <= conf.evidence_max_dtheta_rad
        if not ok.any():
            return frame_old
        ok &= self.sequence_similarity(np.array([frame_new]), frames)[0] >= sim - conf.pair_tolerance
        dist = np.where(ok, np.hypot(pose[:, 0] - here[0], pose[:, 1] - here[1]), np.inf)
        nearest = int(np.argmin(dist))
        return int(frames[nearest]) if np.isfinite(dist[nearest]) else frame_old

    def scored_candidates(self, seg: int, prev_node: int) -> tuple[list[Scored], float]:
        """The candidates of ``evidence``, best combined score first, and the similarity they must reach."""
        if self.frame_evidence:
            return self.frame_candidates(seg), self.conf.frame_min_similarity
        query = self.desc[self.keyframes[seg]]  # (k, D)
        return self.score(seg, query, self.candidates(seg, exclude={prev_node})), self.conf.min_similarity

    def rivals(self, chosen: Scored, scored: list[Scored]) -> list[Scored]:
        """The candidates the ``chosen`` one could be confused with: not it, not linked to it, farther than
        ``rival_distance_m`` from it and, with frame evidence, matched at a frame that far from the chosen
        one's. Two places whose matched frames lie at one spot of the map are that spot seen on two visits
        (a place and the segment tied to it, or a corridor drawn as two), not a look-alike elsewhere: on the
        panoramic part-A renders 23 of 38 closures refused as ambiguous had such a rival within 1.5 m of the
        new frame, and 37 of the 38 chosen pairs were true."""
        best = chosen[1]
        near = {best} | {v for v, _ in self.neighbours(best)}
        best_xy = self.node_pose(best)[:2]
        far = [row for row in scored if row[1] not in near
               and float(np.linalg.norm(self.node_pose(row[1])[:2] - best_xy)) > self.conf.rival_distance_m]
        if not self.frame_evidence or not far:
            return far
        spot = self.frame_in_map(chosen[2], np.array([chosen[7]]))[0, :2]
        return [row for row in far if float(np.linalg.norm(
            self.frame_in_map(row[2], np.array([row[7]]))[0, :2] - spot)) > self.conf.rival_distance_m]
