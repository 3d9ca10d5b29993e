"""What a loop factor ties: the pair of frames a closure matched, measured from the images where they can.

:class:`PairMeasurement` extends the map under construction with the checks and measurements of one
loop-closure attempt: the panoramas' compass (the turn between two 360° views), or two perspective views
(where the newer camera stood seen from the older, :mod:`vtslam_cli.core.mapping.view_pose`) on the frame
pairs worth checking, with the re-measurement from the frame the robot passed nearest, the test that the
earlier visit passed the spot at all and the test that the odometry's drift allows the measured offset;
and the loop factor's measurement from what was measured. The online step that decides on the attempt is
:mod:`vtslam_cli.core.mapping.graph_build.builder`.
"""

from __future__ import annotations

import math

import numpy as np

from vtslam_cli.core.geometry import compose, relative, wrap_angle
from vtslam_cli.core.mapping.graph_build.state import MapState
from vtslam_cli.core.mapping.view_pose import ViewPose
from vtslam_cli.errors import ShapeError


class PairMeasurement(MapState):
    """The image checks and the loop measurement of the latest loop-closure attempt."""

    def compass_check(self, frame_new: int, frame_old: int) -> float:
        """Ask the inputs' compass about the pair: keeps the turn for the loop factor, returns the agreement.

        NaN without a compass (a NaN agreement passes every threshold check).
        """
        self.loop_yaw_rad = self.loop_agreement = float("nan")
        if self.inp.compass is None:
            return float("nan")
        yaw_rad, agreement = (float(v) for v in self.inp.compass(int(frame_new), int(frame_old)))
        if not (math.isfinite(yaw_rad) and math.isfinite(agreement)):
            raise ShapeError(f"compass({frame_new}, {frame_old}) must give a finite turn (rad) and agreement, got "
                             f"{yaw_rad}, {agreement}")
        self.loop_yaw_rad, self.loop_agreement = yaw_rad, agreement
        return agreement

    def view_pair_options(self, new: np.ndarray, old: np.ndarray, sim: np.ndarray, dist_m: np.ndarray,
                          nodes: np.ndarray) -> dict[int, list[tuple[int, int, float]]]:
        """Per candidate node, up to ``view_pairs`` frame pairs (new, old, similarity) that look alike enough
        (``frame_min_similarity``), whose views the builder checks in turn.

        The best-looking pair of a forward revisit often lies metres from the revisited spot (down a
        corridor, the views of a few metres look alike) and its two views then share too few matches,
        while a pair the robot took at one spot looks a little less alike. So the most alike pairs and the
        pairs nearest each other in the map take turns, the best-looking first; a pair whose two frames
        both lie within ``view_retry_spacing_m`` (at least ``evidence_spacing_m``) of travel of a pair
        already taken is skipped. The pairs after the first are checked only where the odometry drifts
        little between their frames (:meth:`other_pairs_allowed`).
        """
        conf = self.conf
        spacing = max(conf.view_retry_spacing_m, conf.evidence_spacing_m)
        options: dict[int, list[tuple[int, int, float]]] = {}
        alike = sim >= conf.frame_min_similarity
        for node in np.unique(nodes[alike]).tolist():
            idx = np.flatnonzero(alike & (nodes == node))
            by_sim = idx[np.lexsort((dist_m[idx], -sim[idx]))]
            by_near = idx[np.lexsort((-sim[idx], dist_m[idx]))]
            taken: list[int] = []
            for i in (int(k) for pair in zip(by_sim, by_near, strict=True) for k in pair):
                if len(taken) == conf.view_pairs:
                    break
                if all(abs(self.path_m[new[i]] - self.path_m[new[j]]) >= spacing
                       or abs(self.path_m[old[i]] - self.path_m[old[j]]) >= spacing for j in taken):
                    taken.append(i)
            options[int(node)] = [(int(new[i]), int(old[i]), float(sim[i])) for i in taken]
        return options

    def image_check(self, node: int, frame_new: int, frame_old: int, sim: float, retry: bool = True) -> str:
        """Measure the pair from the images where the inputs can; the reason to refuse it, or "".

        With a compass: the panoramas' turn, refused when they line up worse than
        ``min_compass_agreement``. With views: where ``frame_new``'s camera stood seen from
        ``frame_old``'s, refused when fewer than ``min_view_inliers`` matches agree with the two views'
        geometry (they do not see one scene) and, with ``retry``, so do the frames around ``frame_old``
        (:meth:`view_from_nearby`); the pair is then re-measured against the frame of the
        earlier visit that the robot passed nearest to that spot (:meth:`nearest_view_frame`), kept when
        it is seen as well; refused when the earlier visit passed no nearer than ``view_revisit_m`` to
        the spot (from a doorway the robot sees a corridor it does not enter), when fewer matches agree than
        the odometry's drift between the two asks for (:meth:`inliers_needed`), and when the views put the
        newer frame where the odometry's drift cannot (:meth:`odometry_disagreement` above
        ``view_odometry_chi2``). The frames the closure ties are left in ``loop_frame_new`` and
        ``loop_frame_old``: where the earlier visit passed no nearer than that, the pair where the newer
        segment's track passed nearer further on (:meth:`revisit_check`).
        """
        conf = self.conf
        self.loop_frame_old, self.loop_frame_new, self.loop_view = int(frame_old), int(frame_new), None
        if (agreement := self.compass_check(frame_new, frame_old)) < conf.min_compass_agreement:
            return (f"frames {frame_new} and {frame_old} (similarity {sim:.3f} to node {node}) were not taken at "
                    f"one spot: their panoramas line up at no turn (compass agreement {agreement:.2f} < "
                    f"{conf.min_compass_agreement:.2f})")
        if self.inp.view_pose is None:
            return ""
        view = self.inp.view_pose(int(frame_new), int(frame_old))
        if view is None or view.inliers < conf.min_view_inliers:
            if (retried := self.view_from_nearby(node, frame_new, frame_old) if retry else None) is None:
                seen = "too few matches for" if view is None else f"only {view.inliers} matches agree with"
                return (f"frames {frame_new} and {frame_old} (similarity {sim:.3f} to node {node}) do not see one "
                        f"scene: {seen} their two-view geometry (< {conf.min_view_inliers})"
                        + (f", nor with the frames around {frame_old}" if retry else ""))
            self.loop_frame_old, view = retried
        nearer = self.nearest_view_frame(frame_new, self.loop_frame_old, view.pose)
        if nearer != self.loop_frame_old:
            again = self.inp.view_pose(int(frame_new), nearer)
            if again is not None and again.inliers >= conf.min_view_inliers:
                view, self.loop_frame_old = again, nearer
        refusal, view = self.revisit_check(node, frame_new, sim, view)
        if refusal:
            return refusal
        frame_new = self.loop_frame_new
        if view.inliers < (need := self.inliers_needed(frame_new, self.loop_frame_old)):
            return (f"frames {frame_new} and {self.loop_frame_old} (similarity {sim:.3f} to node {node}): only "
                    f"{view.inliers} matches agree with their two-view geometry, and the odometry drifts "
                    f"{self.drift_sigma_m(frame_new, self.loop_frame_old):.1f} m between them (> "
                    f"{conf.view_pair_max_sigma_m:.1f} m), too far to tell a look-alike spot; that needs "
                    f"{need}")
        off_m, d2 = self.odometry_disagreement(frame_new, self.loop_frame_old, view.pose)
        if conf.view_odometry_chi2 and d2 > conf.view_odometry_chi2:
            return (f"frames {frame_new} and {self.loop_frame_old} (similarity {sim:.3f} to node {node}): the views "
                    f"put frame {frame_new} {off_m:.2f} m from where the odometry has it, more than its drift "
                    f"allows (chi-square {d2:.1f} > {conf.view_odometry_chi2:.1f}; a look-alike spot)")
        self.loop_view = view
        return ""

    def revisit_check(self, node: int, frame_new: int, sim: float, view: ViewPose) -> tuple[str, ViewPose]:
        """Whether the earlier visit passed within ``view_revisit_m`` of where ``frame_new`` was taken (``view``
        seen from ``loop_frame_old``), or the newer segment's track did around it (:meth:`nearest_pass`)
        and the views of that pair see one scene: the reason to refuse, or "" and the view of the pair the
        closure ties (then in ``loop_frame_new``, ``loop_frame_old``).

        A forward camera sees the place it drives into from a metre or two before it: the frame that looks
        most alike may stand farther off the earlier track than ``view_revisit_m`` while the frames after it
        drive along that track. That pair is measured from its own views: carried over from the first
        pair's, the offset would take its heading error times the metres between them.
        """
        conf = self.conf
        around, offset = self.spot_offsets(frame_new, self.loop_frame_old, view.pose)
        passed_m = float(np.hypot(offset[:, 0], offset[:, 1]).min(initial=np.hypot(*view.pose[:2])))
        if passed_m <= conf.view_revisit_m:
            return "", view
        refusal = (f"frame {frame_new} (similarity {sim:.3f} to node {node}) sees that place from {passed_m:.2f} m "
                   f"off the earlier visit's path (> {conf.view_revisit_m:.2f} m): a view of it, not a revisit")
        if (pair := self.nearest_pass(frame_new, self.loop_frame_old, view.pose, around)) is None:
            return refusal, view
        again = self.inp.view_pose(*pair) if self.inp.view_pose is not None else None
        if again is None or again.inliers < conf.min_view_inliers:
            return (refusal + f"; nor do frames {pair[0]} and {pair[1]}, where its track passed within "
                    f"{conf.view_revisit_m:.2f} m, see one scene"), view
        self.loop_frame_new, self.loop_frame_old = pair
        return "", again

    def nearest_pass(self, frame_new: int, frame_old: int, seen: np.ndarray, olds: np.ndarray
                     ) -> tuple[int, int] | None:
        """The frame pair (newer, older) where the newer segment's track passed within ``view_revisit_m`` of
        the earlier visit's frames ``olds`` (those around ``frame_old``, :meth:`spot_offsets`), facing most
        alike (then nearest), or None: both tracks placed by ``seen`` (``frame_new`` seen from ``frame_old``)
        and the raw odometry, the newer within ``pair_search_m`` of travel of ``frame_new`` (a few metres of it
        drift little); pairs facing within ``evidence_max_dtheta_rad`` of each other and
        ``min_revisit_path_m`` of travel apart."""
        conf = self.conf
        seg = int(self.segment_of(np.array([frame_new]))[0])
        ours = np.arange(int(self.inp.seg_start[seg]), int(self.inp.seg_end[seg]) + 1)
        ours = ours[np.abs(self.path_m[ours] - self.path_m[frame_new]) <= conf.pair_search_m]
        if not len(olds):
            return None
        spot = compose(self.raw[frame_old], seen)
        placed = compose(np.broadcast_to(spot, (len(ours), 3)), relative(self.raw[frame_new], self.raw[ours]))
        gap = placed[:, None, :] - self.raw[olds][None, :, :]  # (K_new, K_old, 3)
        dist = np.hypot(gap[..., 0], gap[..., 1])
        turn = np.abs(wrap_angle(gap[..., 2]))
        ok = ((dist <= conf.view_revisit_m) & (turn <= conf.evidence_max_dtheta_rad)
              & (self.path_m[ours][:, None] - self.path_m[olds][None, :] >= conf.min_revisit_path_m))
        if not ok.any():
            return None
        rows, cols = np.nonzero(ok)
        best = np.lexsort((dist[rows, cols], turn[rows, cols]))[0]
        return int(ours[rows[best]]), int(olds[cols[best]])

    def inliers_needed(self, frame_new: int, frame_old: int) -> int:
        """The agreeing matches a views pair needs: ``min_view_inliers``, and ``min_view_inliers_drifted`` where
        the odometry drifts more than ``view_pair_max_sigma_m`` between the two frames.

        Views of two look-alike places share up to some 55 agreeing matches (rendered COLD forward pairs 4 m
        or more apart). Where the odometry knows the two frames' offset well, its drift check refuses those;
        where it drifts several metres it cannot, and the views alone must tell the places apart.
        """
        if self.gt_mode or self.drifts_little(frame_new, frame_old):
            return self.conf.min_view_inliers
        return self.conf.min_view_inliers_drifted

    def odometry_disagreement(self, frame_new: int, frame_old: int, seen: np.ndarray) -> tuple[float, float]:
        """How far (m) and how improbably (chi-square, 2 dof) the views' position of ``frame_new`` seen from
        ``frame_old`` lies from the raw odometry's, under the odometry's drift between the two frames
        (:meth:`drift_cov`) and the views' own error (``view_sigma_m``). Ground-truth poses: (0, 0).

        A look-alike spot some metres along a corridor whose walls repeat a pattern agrees with the views
        as well as the right one; only the odometry tells them apart.
        """
        if self.gt_mode:
            return 0.0, 0.0
        error = np.asarray(seen[:2], np.float64) - relative(self.raw[frame_old], self.raw[frame_new])[:2]
        cov = self.offset_cov(frame_old, frame_new)
        return float(np.hypot(*error)), float(error @ np.linalg.solve(cov, error))

    def offset_cov(self, frame_old: int, frame_new: int) -> np.ndarray:
        """Covariance (2, 2) of the views' position of ``frame_new`` seen from ``frame_old`` against the raw
        odometry's: the odometry's drift between the two (:meth:`drift_cov`) and the views' own error."""
        return self.drift_cov(frame_old, frame_new)[:2, :2] + self.conf.view_sigma_m**2 * np.eye(2)

    def frames_around(self, frame_new: int, frame_old: int) -> np.ndarray:
        """The frames within ``pair_search_m`` of travel of ``frame_old`` that the robot drove before
        ``frame_new`` (``min_revisit_path_m`` at least)."""
        conf = self.conf
        return np.flatnonzero((np.abs(self.path_m - self.path_m[frame_old]) <= conf.pair_search_m)
                              & (self.path_m[frame_new] - self.path_m >= conf.min_revisit_path_m))

    def view_from_nearby(self, node: int, frame_new: int, frame_old: int) -> tuple[int, ViewPose] | None:
        """The first frame of ``node``'s visits around ``frame_old`` (:meth:`frames_around`, one per
        ``view_retry_spacing_m`` of travel, nearest first) whose view agrees with ``frame_new``'s on
        ``min_view_inliers`` matches, and that view; None where none does. Frames of the places before and
        after are not asked: a match there says the robot saw them, not ``node`` (through a doorway, the
        room beyond).

        The frame that looks most like a forward revisit often lies a metre or two along the earlier track
        from where the camera stood, too far round a corner or too close to a wall for the views to match.
        """
        conf = self.conf
        if conf.view_retry_spacing_m <= 0 or not self.drift_tells_apart(frame_new, frame_old):
            return None
        frames = self.frames_around(frame_new, frame_old)
        visits = [(int(self.inp.seg_start[m]), int(self.inp.seg_end[m])) for m in self.node_members[node]]
        frames = frames[np.any([(frames >= lo) & (frames <= hi) for lo, hi in visits], axis=0)]
        travel = self.path_m[frames] - self.path_m[frame_old]
        _, first = np.unique(np.round(travel / conf.view_retry_spacing_m), return_index=True)
        picks = frames[first][np.argsort(np.abs(travel[first]), kind="stable")]
        for frame in picks[picks != frame_old].tolist():
            view = self.inp.view_pose(int(frame_new), frame)
            if view is not None and view.inliers >= conf.min_view_inliers:
                return frame, view
        return None

    def drift_tells_apart(self, frame_new: int, frame_old: int) -> bool:
        """Whether the odometry would refuse a look-alike spot ``pair_search_m`` off the right one between
        the two frames (:meth:`odometry_disagreement`): where it drifts more, a view matched from the frames
        around ``frame_old`` may be of any of them, and only the best-looking pair is measured."""
        if self.gt_mode or not self.conf.view_odometry_chi2:  # exact poses; no drift check to lean on
            return self.gt_mode
        return self.conf.pair_search_m**2 / self.drift_sigma_m(frame_new, frame_old) ** 2 > self.conf.view_odometry_chi2

    def other_pairs_allowed(self, frame_new: int, frame_old: int) -> bool:
        """Whether pairs other than the best-looking one may be checked (``view_pairs``): where the drift check
        stands behind them and the odometry's drift between the two frames is at most
        ``view_pair_max_sigma_m``. Where it drifts more, a look-alike spot passes the check as easily as the
        right one, and each further pair checked is another chance for one to."""
        if self.gt_mode or not self.conf.view_odometry_chi2:
            return self.gt_mode
        return self.drifts_little(frame_new, frame_old)

    def drifts_little(self, frame_new: int, frame_old: int) -> bool:
        """Whether the odometry drifts at most ``view_pair_max_sigma_m`` between the two frames
        (:meth:`drift_sigma_m`): little enough for its drift check to refuse a look-alike spot."""
        return self.drift_sigma_m(frame_new, frame_old) <= self.conf.view_pair_max_sigma_m

    def drift_sigma_m(self, frame_new: int, frame_old: int) -> float:
        """1 σ (m, worst direction) of :meth:`offset_cov`: how far the views may put ``frame_new`` seen from
        ``frame_old`` from where the raw odometry has it."""
        return float(np.sqrt(np.linalg.eigvalsh(self.offset_cov(frame_old, frame_new))[-1]))

    def spot_offsets(self, frame_new: int, frame_old: int, seen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The frames around ``frame_old`` (:meth:`frames_around`) and where ``frame_new``'s spot lies seen
        from each (K, 3), placed by ``seen`` (``frame_new`` seen from ``frame_old``) and the raw odometry
        around ``frame_old`` (a few metres of it drift little)."""
        frames = self.frames_around(frame_new, frame_old)
        spot = compose(self.raw[frame_old], seen)
        return frames, relative(self.raw[frames], np.broadcast_to(spot, (len(frames), 3)))

    def nearest_view_frame(self, frame_new: int, frame_old: int, seen: np.ndarray) -> int:
        """The frame of the earlier visit the robot passed nearest to where ``frame_new`` was taken.

        ``seen`` is ``frame_new``'s pose measured from ``frame_old``; the candidates are the frames of
        :meth:`spot_offsets` (those of a neighbouring place too: a forward view matches a place from a few
        metres before it), facing within ``evidence_max_dtheta_rad`` of that pose.
        """
        conf = self.conf
        frames, offset = self.spot_offsets(frame_new, frame_old, seen)
        if not len(frames):
            return int(frame_old)
        dist = np.where(np.abs(wrap_angle(offset[:, 2])) <= conf.evidence_max_dtheta_rad,
                        np.hypot(offset[:, 0], offset[:, 1]), np.inf)
        best = int(np.argmin(dist))
        return int(frames[best]) if np.isfinite(dist[best]) else int(frame_old)

    def loop_seen(self) -> np.ndarray:
        """(3,) the latest attempt's newer frame seen from the older: measured from the views, turned by
        the compass, or (forward camera, nothing measured) taken from one spot facing the same way."""
        if self.loop_view is not None:
            return self.loop_view.pose.astype(np.float64)
        return np.array([0.0, 0.0, 0.0 if math.isnan(self.loop_yaw_rad) else self.loop_yaw_rad])

    def heading_note(self) -> str:
        """The latest loop attempt's measurement from the images, for its decision's reason ("" without one)."""
        if self.loop_view is not None:
            x, y, turn = self.loop_view.pose
            return (f", from the views: offset ({x:+.2f}, {y:+.2f}) m, heading {math.degrees(turn):+.0f}° "
                    f"({self.loop_view.inliers} matches agree)")
        if math.isnan(self.loop_yaw_rad):
            return ""
        return (f", heading from the images {math.degrees(self.loop_yaw_rad):+.0f}° (compass agreement "
                f"{self.loop_agreement:.2f})")

    def loop_measurement(self, seg: int, member: int, frame_new: int, frame_old: int) -> np.ndarray:
        """Pose (3,) of ``seg``'s variable seen from ``member``'s that the loop factor ties (raw poses within
        each segment), ``frame_new`` standing where :meth:`loop_seen` puts it from ``frame_old``: at one
        spot facing the same way, turned by the compass, or where the two views place it.
        """
        offset_old = relative(self.raw[self.rep[member]], self.raw[frame_old])
        offset_new = relative(self.raw[self.rep[seg]], self.raw[frame_new])
        seen = compose(offset_old, self.loop_seen())  # frame_new's pose seen from member's
        return compose(seen, relative(offset_new, np.zeros(3)))
