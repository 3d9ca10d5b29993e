"""The segment stage on a synthetic run folder: artefacts, skipping, lineage, bad input."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from tests.support.segment_data import make_segment_run
from vtslam_cli.core.mapping.lambda2 import SimilarityMapping
from vtslam_cli.core.mapping.segment import BoundaryPlacement, SegmentConfig, ValleyRule
from vtslam_cli.errors import ArtefactError
from vtslam_cli.io.artefacts import read_manifest
from vtslam_cli.io.descriptors import write_descriptors
from vtslam_cli.io.schemas import DESCRIPTORS, FRAMES, SEGMENTS
from vtslam_cli.io.segments_table import read_segment_frames, read_segments
from vtslam_cli.stages import segment as stage

CONF = SegmentConfig(window=12, gamma=0.5, delta=0.03, valley_rule=ValleyRule.FIXED,
                     similarity=SimilarityMapping.GAUSSIAN, boundary=BoundaryPlacement.NCUT)


def test_writes_both_artefacts_then_skips(tmp_path: Path) -> None:
    run = make_segment_run(tmp_path)
    first = stage.run(CONF, run)
    assert not first.skipped and first.frames == 240 and first.segments >= 2
    per_frame, manifest = read_segment_frames(run)
    segments, _ = read_segments(run)
    assert len(per_frame.lambda2) == 240 and np.isnan(per_frame.lambda2[:11]).all()
    assert int(per_frame.is_valley.sum()) == first.valleys
    assert len(segments) == first.segments and segments.end[-1] == 239
    assert np.array_equal(per_frame.segment, segments.labels(240))
    assert manifest.extra["window"] == 12 and manifest.config["similarity"] == CONF.similarity.value
    second = stage.run(CONF, run)
    assert second.skipped and second.segments == first.segments
    again = stage.run(CONF, run, overwrite=True)
    assert not again.skipped
    changed = stage.run(dataclasses.replace(CONF, delta=0.05), run)
    assert not changed.skipped


def test_artefacts_of_an_older_schema_are_recomputed(tmp_path: Path) -> None:
    run = make_segment_run(tmp_path)
    stage.run(CONF, run)
    manifest_path = SEGMENTS.path(run).with_name("segments.manifest.json")
    record = json.loads(manifest_path.read_text())
    record["schema_version"] = SEGMENTS.schema_version - 1
    manifest_path.write_text(json.dumps(record))
    with pytest.raises(ArtefactError, match="schema version"):
        read_segments(run)
    assert not stage.run(CONF, run).skipped
    segments, manifest = read_segments(run)
    assert manifest.schema_version == SEGMENTS.schema_version and len(segments) >= 2


def test_evaluate_against_rooms(tmp_path: Path) -> None:
    run = make_segment_run(tmp_path, seed=3)
    stage.run(CONF, run)
    scores = stage.evaluate(run, tolerance=5)
    assert scores.frames == 240 and scores.purity > 0.8 and scores.boundary_f1 > 0.6


def test_stale_descriptors_are_refused(tmp_path: Path) -> None:
    run = make_segment_run(tmp_path)
    frames_path = FRAMES.path(run)
    manifest = read_manifest(frames_path)
    # rewrite the frames table (new checksum) without re-embedding
    from vtslam_cli.io.artefacts import write_table
    from vtslam_cli.io.frames_table import frames_to_table, read_frames

    frames, _ = read_frames(run)
    table = frames_to_table(dataclasses.replace(frames, sequence="other"))
    write_table(frames_path, table, artefact=FRAMES.name, schema_version=FRAMES.schema_version, stage="frames",
                config=manifest.config, inputs=manifest.inputs, extra=manifest.extra)
    with pytest.raises(ArtefactError, match="stale"):
        stage.run(CONF, run)
    assert not (run / "segments.parquet").exists()


def test_descriptors_for_other_frames_are_refused(tmp_path: Path) -> None:
    run = make_segment_run(tmp_path)
    frames_sha = read_manifest(FRAMES.path(run)).sha256
    desc = np.ones((10, 4), np.float32) / 2
    write_descriptors(DESCRIPTORS.path(run), [desc], count=10, dim=4, frame=np.arange(10), stage="embed",
                      config={}, inputs={FRAMES.name: frames_sha})
    with pytest.raises(ArtefactError, match="cover 10 frames"):
        stage.run(CONF, run)


def test_window_fitted_to_sparse_frames_is_recorded(tmp_path: Path) -> None:
    """Keyframes several frames apart get a shorter window; the manifest and the λ2 figure's view use it."""
    from tests.support.segment_data import rooms_sequence
    from vtslam_cli.stages.plot import lambda2_view

    run = make_segment_run(tmp_path)
    desc = rooms_sequence(0, 2400)[0][::10]  # every tenth frame of a denser walk: 240 keyframes
    write_descriptors(DESCRIPTORS.path(run), [desc], count=240, dim=desc.shape[1], frame=np.arange(240),
                      stage="embed", config={}, inputs={FRAMES.name: read_manifest(FRAMES.path(run)).sha256})
    conf = dataclasses.replace(CONF, window=20, window_change=0.3, valley_rule=ValleyRule.ADAPTIVE)
    stage.run(conf, run)
    per_frame, manifest = read_segment_frames(run)
    window = manifest.extra["window"]
    assert 3 <= window < 20 and manifest.config["window"] == 20
    assert manifest.extra["scale_frames"] == round(conf.scale_frames * window / 20)
    assert np.isnan(per_frame.lambda2[:window - 1]).all() and np.isfinite(per_frame.lambda2[window - 1:]).all()
    assert stage.recorded_config(run).window == window and lambda2_view(run).window == window


def test_missing_descriptors(tmp_path: Path) -> None:
    run = make_segment_run(tmp_path)
    DESCRIPTORS.path(run).unlink()
    with pytest.raises(ArtefactError, match="not found"):
        stage.run(CONF, run)


def test_rendered_office_holds_its_level(request: pytest.FixtureRequest) -> None:
    """Default configuration on the rendered test office (default encoder): the level reached when tuned."""
    try:
        run = request.getfixturevalue("sim_office_run")
    except pytest.FixtureLookupError:
        pytest.skip("fixture sim_office_run (frames + descriptors of sim_office) is not available")
    from vtslam_cli.core.evaluation.segment_eval import evaluate_segments
    from vtslam_cli.core.mapping.segment import segment_descriptors
    from vtslam_cli.io.config import load_config, section
    from vtslam_cli.io.descriptors import read_descriptors
    from vtslam_cli.io.frames_table import read_frames

    frames, _ = read_frames(run)
    conf = section(load_config(), "segment", SegmentConfig)
    result = segment_descriptors(read_descriptors(run).descriptors, conf)
    scores = evaluate_segments(result.segments.start, result.segments.representative, frames.room,
                               tolerance=5, in_doorway=frames.in_doorway)
    # measured with the adaptive rule 0.52 / 0.64 / 0.86 / 0.71 (the fixed δ = 0.05 gave 0.53 / 0.67 / 0.86 /
    # 0.88; 3 Hz office: room visits are as short as the 30-frame window)
    assert scores.boundary_f1 >= 0.5 and scores.purity >= 0.6
    assert scores.rooms_covered >= 0.8 and scores.over_segmentation <= 2.0


def test_window_longer_than_the_recording_is_refused(tmp_path: Path) -> None:
    from vtslam_cli.errors import InputError

    run = make_segment_run(tmp_path, n_frames=30)
    with pytest.raises(InputError, match=r"segment\.window is 31 frames, longer than the recording \(30\)"):
        stage.run(dataclasses.replace(CONF, window=31), run)
    assert not (run / "segments.parquet").exists()
