import dataclasses
from pathlib import Path

import numpy as np
import pytest

from tests.support.datasets import make_cold
from tests.support.embed_data import make_image_cold, make_vpr_dataset, save_tiny_torchscript
from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.core.evaluation.vpr import VprConfig
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.descriptors import read_descriptors
from vtslam_cli.io.images import read_image_bgr
from vtslam_cli.models.encoders import load_encoder
from vtslam_cli.stages import embed as embed_stage
from vtslam_cli.stages import frames as frames_stage
from vtslam_cli.stages import vpr as vpr_stage

CONF = EmbedConfig(short_side_px=48, batch_size=2, workers=2, checkpoint_frames=3)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("embed")
    frames_stage.run(make_image_cold(root / "seq", n=7), root / "run")
    return root / "run"


def fresh_run(tmp_path: Path, **kwargs: object) -> Path:
    frames_stage.run(make_image_cold(tmp_path / "seq", **kwargs), tmp_path / "run")  # type: ignore[arg-type]
    return tmp_path / "run"


def test_descriptors_match_the_encoder_and_the_frames(run_dir: Path, tmp_path: Path) -> None:
    out = embed_stage.run(CONF, run_dir, tmp_path / "out")
    assert not out.skipped and out.frames == 7 and out.dim == 2688 and out.resumed_frames == 0
    loaded = read_descriptors(tmp_path / "out")
    assert loaded.descriptors.shape == (7, 2688) and np.array_equal(loaded.frame, np.arange(7))
    assert np.allclose(np.linalg.norm(loaded.descriptors, axis=1), 1.0, atol=1e-5)
    assert loaded.encoder == out.encoder and loaded.encoder.startswith("efficientnet-lite0-spp@")
    assert loaded.manifest.extra["encoder_name"] == "efficientnet-lite0-spp"
    encoder = load_encoder("efficientnet-lite0-spp", short_side_px=48)
    paths = sorted((run_dir.parent / "seq" / "std_cam").iterdir())
    direct = encoder.forward(np.stack([encoder.preprocess(read_image_bgr(p)) for p in paths]))
    assert np.allclose(loaded.descriptors, direct, atol=1e-5)
    assert not (tmp_path / "out" / embed_stage.PARTIAL_DIR).exists()


def test_second_run_skips_and_a_new_encoder_setting_reruns(run_dir: Path, tmp_path: Path) -> None:
    embed_stage.run(CONF, run_dir, tmp_path)
    assert embed_stage.run(CONF, run_dir, tmp_path).skipped
    assert embed_stage.run(dataclasses.replace(CONF, batch_size=3, workers=0), run_dir, tmp_path).skipped
    assert not embed_stage.run(dataclasses.replace(CONF, short_side_px=40), run_dir, tmp_path).skipped
    assert not embed_stage.run(dataclasses.replace(CONF, short_side_px=40), run_dir, tmp_path, overwrite=True).skipped


def test_resumes_after_an_interruption(run_dir: Path, tmp_path: Path) -> None:
    conf = dataclasses.replace(CONF, checkpoint_frames=2, batch_size=1)

    def interrupt_at_5(done: int, total: int | None, note: str = "") -> None:
        if done >= 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        embed_stage.run(conf, run_dir, tmp_path / "a", progress=interrupt_at_5)
    assert not (tmp_path / "a" / "descriptors.npz").exists()
    assert len(list((tmp_path / "a" / embed_stage.PARTIAL_DIR).glob("chunk-*.npy"))) == 2
    resumed = embed_stage.run(conf, run_dir, tmp_path / "a")
    assert resumed.resumed_frames == 4 and not resumed.skipped
    embed_stage.run(conf, run_dir, tmp_path / "b")
    assert np.array_equal(read_descriptors(tmp_path / "a").descriptors, read_descriptors(tmp_path / "b").descriptors)


def test_a_changed_setting_discards_the_partial_chunks(run_dir: Path, tmp_path: Path) -> None:
    conf = dataclasses.replace(CONF, checkpoint_frames=2, batch_size=1)

    def interrupt(done: int, total: int | None, note: str = "") -> None:
        if done >= 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        embed_stage.run(conf, run_dir, tmp_path, progress=interrupt)
    assert embed_stage.run(dataclasses.replace(conf, short_side_px=40), run_dir, tmp_path).resumed_frames == 0


def test_corrupt_image_names_the_file_and_writes_nothing(tmp_path: Path) -> None:
    run = fresh_run(tmp_path, n=5)
    bad = sorted((tmp_path / "seq" / "std_cam").iterdir())[3]
    bad.write_bytes(b"\x00garbage")
    with pytest.raises(InputError, match=bad.name):
        embed_stage.run(CONF, run, run)
    assert not (run / "descriptors.npz").exists() and not (run / "descriptors.manifest.json").exists()


def test_frames_without_images(tmp_path: Path) -> None:
    seq = make_cold(tmp_path / "seq")
    for p in (seq / "std_cam").iterdir():
        p.unlink()
    (seq / "std_cam").rmdir()
    frames_stage.run(seq, tmp_path / "run")
    with pytest.raises(InputError, match="no images"):
        embed_stage.run(CONF, tmp_path / "run")


def test_no_frames_table(tmp_path: Path) -> None:
    with pytest.raises(ArtefactError, match=r"frames\.parquet"):
        embed_stage.run(CONF, tmp_path)


def test_images_of_different_sizes_and_any_worker_count(tmp_path: Path) -> None:
    run = fresh_run(tmp_path, n=5, sizes={1: (60, 60), 3: (40, 80)})
    encoder = load_encoder(f"torchscript:{save_tiny_torchscript(tmp_path / 'tiny.pt')}", short_side_px=32)
    paths = [str(p) for p in sorted((tmp_path / "seq" / "std_cam").iterdir())]
    inline = np.concatenate(list(embed_stage.encode_images(encoder, paths, batch_size=4, workers=0)))
    threaded = np.concatenate(list(embed_stage.encode_images(encoder, paths, batch_size=2, workers=3)))
    single = np.concatenate([encoder.forward(encoder.preprocess(read_image_bgr(p))[None]) for p in paths])
    assert np.allclose(inline, single, atol=1e-6) and np.allclose(threaded, single, atol=1e-6)
    out = embed_stage.run(CONF, run, encoder=encoder)
    assert out.dim == 8 and out.encoder == encoder.identity


def test_vpr_evaluate_on_a_tiny_set(tmp_path: Path) -> None:
    dataset = make_vpr_dataset(tmp_path / "vpr", n=6)
    encoder = load_encoder("efficientnet-lite0-spp", short_side_px=48)
    report = vpr_stage.evaluate(CONF, VprConfig(), dataset, encoder=encoder)
    assert report.queries == report.references == 6 and report.dim == 2688
    assert report.metrics.recall_at_k[1] == 1.0  # queries are references plus a little noise
    whitened = vpr_stage.evaluate(CONF, VprConfig(whitening_dims=3, sequence_length=2), dataset, encoder=encoder)
    assert whitened.whitening_dims == 3 and whitened.dim == 3 and whitened.sequence_length == 2


def test_sim_office_run_fixture(sim_office_run: Path) -> None:
    loaded = read_descriptors(sim_office_run)
    n = len(loaded.frame)
    assert n > 100 and loaded.descriptors.shape == (n, 2688) and loaded.encoder.startswith("efficientnet-lite0-spp@")
    desc = loaded.descriptors
    consecutive = float(np.mean(np.sum(desc[1:] * desc[:-1], axis=1)))
    far = float(np.mean(np.sum(desc[: n // 2] * desc[n - n // 2 :][::-1], axis=1)))
    assert consecutive > far + 0.1  # rendered neighbours look alike, distant frames less


def test_checkpoints_by_time_save_a_run_shorter_than_a_frame_checkpoint(
    run_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    conf = dataclasses.replace(CONF, checkpoint_frames=512, batch_size=1)  # the default 512: no frame checkpoint
    clock = iter(range(0, 10_000, 20))  # every reading of the clock is 20 s of work later
    monkeypatch.setattr(embed_stage.time, "monotonic", lambda: float(next(clock)))

    def interrupt_at_5(done: int, total: int | None, note: str = "") -> None:
        if done >= 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        embed_stage.run(conf, run_dir, tmp_path / "a", progress=interrupt_at_5)
    assert len(list((tmp_path / "a" / embed_stage.PARTIAL_DIR).glob("chunk-*.npy"))) >= 2
    resumed = embed_stage.run(conf, run_dir, tmp_path / "a")
    assert resumed.resumed_frames >= 4
    embed_stage.run(conf, run_dir, tmp_path / "b")
    assert np.array_equal(read_descriptors(tmp_path / "a").descriptors, read_descriptors(tmp_path / "b").descriptors)


def test_partial_state_left_by_a_kill_after_the_final_write_goes_with_the_next_run(
    run_dir: Path, tmp_path: Path
) -> None:
    embed_stage.run(CONF, run_dir, tmp_path)
    leftover = tmp_path / embed_stage.PARTIAL_DIR
    leftover.mkdir()
    (leftover / "state.json").write_text("{}")
    (tmp_path / ".descriptors.npz.tmp-999999999").write_bytes(b"half")
    assert embed_stage.run(CONF, run_dir, tmp_path).skipped
    assert not leftover.exists()


def test_descriptors_are_byte_identical_across_batch_sizes_and_workers(run_dir: Path, tmp_path: Path) -> None:
    """They were not: batch 1 and batch 2 gave rows 1e-7 apart (kernels chosen by batch size)."""
    outs = []
    for k, (batch, workers) in enumerate(((1, 0), (2, 2), (3, 1), (16, 3))):
        embed_stage.run(dataclasses.replace(CONF, batch_size=batch, workers=workers), run_dir, tmp_path / f"{k}")
        outs.append(read_descriptors(tmp_path / f"{k}").descriptors.tobytes())
    assert all(out == outs[0] for out in outs[1:])
