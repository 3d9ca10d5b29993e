"""Hypothesis fuzz of the dataset readers (COLD, TUM, CSV) and the config loader: refusal or a sound result.

Whatever a folder holds, ``read_dataset`` either returns frames whose timestamps strictly increase and
whose poses are finite, or raises a :class:`VtslamError` (one line at the CLI): never another exception,
which would be a traceback. The same for ``load_config`` + ``section`` on any YAML text.

``VTSLAM_FUZZ_EXAMPLES`` sets the examples per fuzzer (default 100 in ``make test``; the issue's
acceptance run used 10,000: ``VTSLAM_FUZZ_EXAMPLES=10000 pytest tests/reliability/test_fuzz_readers.py``).
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.core.appearance.training import TrainConfig
from vtslam_cli.core.evaluation.vpr import VprConfig
from vtslam_cli.core.mapping.align import AlignConfig
from vtslam_cli.core.mapping.graph_build import GraphConfig
from vtslam_cli.core.mapping.segment import SegmentConfig
from vtslam_cli.core.semantics.config import LabelConfig, QueryConfig
from vtslam_cli.core.simulation.simulation import SimulateConfig
from vtslam_cli.errors import VtslamError
from vtslam_cli.io.config import load_config, section
from vtslam_cli.io.datasets import read_dataset

FUZZ = settings(max_examples=int(os.environ.get("VTSLAM_FUZZ_EXAMPLES", "100")), deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

SECTIONS = {"embed": EmbedConfig, "segment": SegmentConfig, "graph": GraphConfig, "label": LabelConfig,
            "query": QueryConfig, "train": TrainConfig, "vpr": VprConfig, "align": AlignConfig,
            "simulate": SimulateConfig}

# --- pieces of text: mostly plausible, with the values that broke readers before (nan, inf, 1e400) ---

special = st.sampled_from(["nan", "-nan", "inf", "-inf", "1e400", "-1e400", "NaN", "Infinity", "0", "-0", "1e-400",
                           "", "x", "1_0", "0x10", "١٢", "1e", ".", "-"])
number = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.floats(-1e4, 1e4).map(lambda v: f"{v:.6f}"), st.integers(-10, 10**6).map(str), special)
junk = st.text(st.characters(blacklist_categories=["Cs"]), max_size=12)
token = st.one_of(number, number, junk)


def _line(fields: int) -> st.SearchStrategy[str]:
    sep = st.sampled_from([" ", "  ", "\t", ",", " # "])
    return st.tuples(st.lists(token, min_size=max(0, fields - 2), max_size=fields + 2), sep).map(
        lambda parts: parts[1].join(parts[0]))


def _text(fields: int) -> st.SearchStrategy[str]:
    return st.lists(st.one_of(_line(fields), st.just(""), st.just("# comment")), max_size=12).map("\n".join)


safe_name = st.text(st.characters(blacklist_characters="/\x00", blacklist_categories=["Cs"]), min_size=1,
                    max_size=40).filter(lambda n: n not in {".", ".."} and len(n.encode()) < 200)
cold_name = st.one_of(
    st.tuples(number, number, number, number).map(lambda v: f"t{v[0]}_x{v[1]}_y{v[2]}_a{v[3]}.jpeg"),
    st.builds(lambda t, x: f"t{t:.6f}_x{x:.6f}_y0.000000_a0.100000.jpeg", st.floats(0, 1e4), st.floats(-50, 50)),
    safe_name,
)
place = st.one_of(st.sampled_from(["CR-A", "1PO-A", "KT-B", "CR", "-", "CR-A-B", ""]), junk)


@contextmanager
def _folder() -> Iterator[Path]:
    root = Path(tempfile.mkdtemp(prefix="vtslam-fuzz-"))
    try:
        yield root / "seq"
    finally:
        shutil.rmtree(root, ignore_errors=True)


def _write(path: Path, content: str | bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8", errors="surrogatepass")


def _sound_or_refused(root: Path) -> None:
    """``read_dataset(root)`` refuses with a VtslamError or returns frames that are sound."""
    try:
        frames = read_dataset(root)
    except VtslamError as exc:
        assert str(exc) and "\n" not in str(exc).strip(), repr(exc)
        return
    n = len(frames.image_name)
    assert n > 0 and frames.timestamp_s.shape == (n,) and frames.pose_gt.shape == (n, 3)
    assert np.isfinite(frames.timestamp_s).all() and np.all(np.diff(frames.timestamp_s) > 0)
    assert np.isfinite(frames.pose_gt).all()
    odom = frames.pose_odom
    assert np.isfinite(odom).all() or np.isnan(odom).all()


contents = st.one_of(st.text(max_size=300), st.binary(max_size=60))


@FUZZ
@given(names=st.lists(cold_name, max_size=6, unique=True),
       places=st.one_of(st.none(), _text(2), st.binary(max_size=40)),
       listed=st.lists(st.tuples(cold_name, place), max_size=6), odom=st.one_of(st.none(), _text(4), contents),
       images=st.booleans())
def test_cold_reader(names: list[str], places: str | bytes | None, listed: list[tuple[str, str]],
                     odom: str | bytes | None, images: bool) -> None:
    with _folder() as root:
        root.mkdir(parents=True)
        if images:
            (root / "std_cam").mkdir()
            for name in names:
                (root / "std_cam" / name).write_bytes(b"")
        if places is not None or listed:
            text = places if places is not None else ""
            if isinstance(text, str):
                text = "\n".join([text, *(f"{a} {b}" for a, b in listed)])
            _write(root / "localization" / "places.lst", text)
        if odom is not None:
            _write(root / "odom_scans" / "odom.tdf", odom)
        _sound_or_refused(root)


stamp_name = st.one_of(st.floats(0, 1e4).map(lambda t: f"{t:.6f}.png"), number.map(lambda t: f"{t}.png"), safe_name)


@FUZZ
@given(names=st.lists(stamp_name, max_size=6, unique=True), poses=st.one_of(_text(8), contents),
       good=st.lists(st.tuples(st.floats(0, 1e4), st.floats(-10, 10), st.floats(-1, 1)), max_size=6),
       file_name=st.sampled_from(["poses.txt", "groundtruth.txt", "poses.tum"]), subfolder=st.booleans())
def test_tum_reader(names: list[str], poses: str | bytes, good: list[tuple[float, float, float]], file_name: str,
                    subfolder: bool) -> None:
    with _folder() as root:
        images = root / "images" if subfolder else root
        images.mkdir(parents=True)
        for name in names:
            (images / name).write_bytes(b"")
        if isinstance(poses, str):
            poses = "\n".join([poses, *(f"{t} {x} {x} 0 0 0 {q} {math.sqrt(1 - q * q)}" for t, x, q in good)])
        _write(root / file_name, poses)
        _sound_or_refused(root)


@FUZZ
@given(names=st.lists(safe_name, max_size=5, unique=True),
       header=st.one_of(st.just("image,timestamp,x,y,theta"), st.just("theta,y,x,timestamp,image"),
                        _line(5), st.just("")),
       rows=st.lists(st.tuples(st.one_of(safe_name, junk), number, number, number, number), max_size=6),
       raw=st.one_of(st.none(), contents), extra=st.one_of(st.none(), _text(5)))
def test_csv_reader(names: list[str], header: str, rows: list[tuple[str, ...]], raw: str | bytes | None,
                    extra: str | None) -> None:
    with _folder() as root:
        (root / "images").mkdir(parents=True)
        for name in names:
            (root / "images" / name).write_bytes(b"")
        if raw is None:
            body = [",".join(row) for row in rows]
            raw = "\n".join([header, *body, *([extra] if extra else [])])
        _write(root / "poses.csv", raw)
        _sound_or_refused(root)


scalar = st.one_of(st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(allow_nan=True), junk,
                   special)
value = st.recursive(scalar, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                     st.dictionaries(junk, inner, max_size=3)), max_leaves=6)


def _section_keys(name: str) -> list[str]:
    import dataclasses

    return [f.name for f in dataclasses.fields(SECTIONS[name])]


config_key = st.sampled_from(sorted(SECTIONS)).flatmap(
    lambda name: st.tuples(st.just(name), st.one_of(st.sampled_from(_section_keys(name)), junk)))
config_layer = st.lists(st.tuples(config_key, value), max_size=5).map(
    lambda items: {name: {key: v for (n, key), v in items if n == name} for (name, _), _ in items})
yaml_text = st.one_of(config_layer.map(lambda d: yaml.safe_dump(d, allow_unicode=True)), st.text(max_size=200),
                      st.binary(max_size=60), _text(2))
override = st.tuples(config_key, value).map(lambda kv: f"{kv[0][0]}.{kv[0][1]}={yaml.safe_dump(kv[1]).strip()}")


@FUZZ
@given(text=yaml_text, overrides=st.lists(st.one_of(override, junk), max_size=2))
def test_config_loader(text: str | bytes, overrides: list[str]) -> None:
    with _folder() as root:
        path = root / "conf.yaml"
        _write(path, text)
        try:
            config = load_config([path], overrides)
            for name, cls in SECTIONS.items():
                section(config, name, cls)
        except VtslamError as exc:
            assert str(exc), repr(exc)
