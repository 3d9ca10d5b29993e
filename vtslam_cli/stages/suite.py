"""``vtslam evaluate suite``: map quality over many recordings, conditions, cameras, odometry levels and draws.

A suite spec (YAML, see ``configs/suites/``) lists COLD trajectories to render (or dataset folders to run
as they are), the conditions, cameras (``forward``, or ``panoramic`` = the ``panoramic`` preset), odometry
noise levels and draws (the odometry seed) to combine, and the configuration to apply. For each
combination the suite renders the sequence unless the cache holds it (keyed by the trajectory files'
hashes and the resolved ``simulate`` section less its odometry keys, so a render is reused by every later
run and report, and every level and draw redraws only its odometry), embeds it unless the cache keeps the
render's descriptors (:class:`~vtslam_cli.stages.descriptor_cache.DescriptorCache`), runs the pipeline
(``stages.pipeline``), evaluates segments, map and queries, and writes ``RUN/evaluation.json`` plus a
completion marker; a rerun skips completed runs, so an interrupted suite
resumes where it stopped. ``REPORT/suite.json`` holds every figure per run, and mean and worst per
recording (over draws) and per group (over recordings, conditions and draws).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import yaml

from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.core.evaluation.suite import (
    Change,
    Tolerance,
    compare,
    direction_of,
    flatten_figures,
    rows_of,
    summarise,
)
from vtslam_cli.core.evaluation.vpr import VprConfig
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.core.semantics.config import QueryConfig
from vtslam_cli.core.simulation.odometry import OdometryNoise
from vtslam_cli.core.simulation.simulation import SimulateConfig
from vtslam_cli.errors import InputError
from vtslam_cli.io.artefacts import atomic_path, file_sha256, json_sha256, write_json
from vtslam_cli.io.config import load_config, section
from vtslam_cli.io.labels_store import read_queries
from vtslam_cli.stages import evaluate_map, pipeline
from vtslam_cli.stages import label as label_stage
from vtslam_cli.stages import segment as segment_stage
from vtslam_cli.stages import simulate as simulate_stage
from vtslam_cli.stages import vpr as vpr_stage
from vtslam_cli.stages.descriptor_cache import DescriptorCache
from vtslam_cli.stages.query import QueryEngine, load_semantic_map

__all__ = [
    "CACHE_ENV",
    "CAMERAS",
    "CONDITIONS",
    "HEADLINE",
    "ODOMETRY_LEVELS",
    "RunPlan",
    "SuiteResult",
    "SuiteSpec",
    "compare_to_baseline",
    "load_baseline",
    "load_spec",
    "load_tolerance",
    "plan_runs",
    "run",
]

#: the render cache folder when the spec names none (a spec's ``cache`` wins)
CACHE_ENV = "VTSLAM_SUITE_CACHE"
CONDITIONS = ("cloudy", "sunny", "night")
CAMERAS = ("forward", "panoramic")
#: the values of ``simulate.odometry_noise``
ODOMETRY_LEVELS = tuple(level.value for level in OdometryNoise)
_CAMERA_PRESET = {"forward": (), "panoramic": ("panoramic",)}
_SPEC_KEYS = frozenset({"name", "description", "data_root", "cache", "recordings", "conditions", "cameras",
                        "odometry_noise", "draws", "config", "set", "queries", "vpr", "segments_tolerance"})
_RECORDING_KEYS = frozenset({"name", "trajectory", "dataset", "set"})
_DONE = ".suite-done.json"
#: a suite run's figures, saved in its run folder (what ``vtslam report`` shows of a run made by a suite)
EVALUATION_FILE = "evaluation.json"
_FORMAT = 1  # of suite.json and the completion markers; a change invalidates both
#: what a run's evaluation measures (2: room-type accuracy; 3: edges with no traversal behind them, in every
#: map); a change re-evaluates completed runs, renders kept
_EVALUATION = 3

#: the figures ``suite.md`` shows (every figure is in ``suite.json``)
HEADLINE = (
    "segments.boundary_f1", "segments.purity", "segments.rooms_covered", "segments.over_segmentation",
    "map.nodes", "map.rooms_covered", "map.nodes_per_room_instance", "map.node_purity", "map.doorway_coverage",
    "map.loop_closures", "map.lc_precision", "map.lc_recall", "map.lc_recall_camera", "map.false_merge_rate",
    "map.ate_raw_m", "map.ate_opt_m", "map.nodes_in_own_room", "map.edges_through_walls",
    "map.edge_paths_through_walls", "map.edges_without_traversal", "query.all.recall_at_1",
    "query.all.accepted_precision", "labels.room_type_accuracy",
)


@dataclasses.dataclass(frozen=True)
class Recording:
    """One recording of a spec: a COLD trajectory to render, or a dataset folder to run as it is."""

    name: str
    path: Path
    rendered: bool  # True: a trajectory rendered per condition/camera/level/draw
    overrides: tuple[str, ...] = ()  # --set overrides of this recording's runs, after the spec's (its building)


@dataclasses.dataclass(frozen=True)
class SuiteSpec:
    """A validated suite spec; paths resolved against the spec file (or ``data_root`` for recordings)."""

    path: Path
    name: str
    recordings: tuple[Recording, ...]
    conditions: tuple[str, ...]
    cameras: tuple[str, ...]
    odometry_noise: tuple[str, ...]
    draws: tuple[int, ...]
    config: tuple[str, ...]
    overrides: tuple[str, ...]
    queries: Path | None
    vpr: tuple[Path, ...]
    cache: Path | None
    segments_tolerance: int
    spec_id: str  # hash of what the spec asks for: a baseline of another spec is refused

    def cache_dir(self, report_dir: Path) -> Path:
        """Where renders are cached: the spec's ``cache``, else ``$VTSLAM_SUITE_CACHE``, else
        ``REPORT/../.vtslam-cache`` (one cache for every report folder beside it)."""
        if self.cache is not None:
            return self.cache
        from_env = os.environ.get(CACHE_ENV)
        if from_env:
            return Path(from_env).expanduser().resolve()
        return Path(report_dir).resolve().parent / ".vtslam-cache"


@dataclasses.dataclass(frozen=True)
class RunPlan:
    """One run of the suite: a recording under a condition, camera, odometry level and draw."""

    recording: Recording
    condition: str  # "as recorded" for a dataset folder
    camera: str
    level: str
    seed: int
    config: dict[str, dict[str, Any]]

    @property
    def run_id(self) -> str:
        return f"{self.recording.name}-{self.condition}-{self.camera}-{self.level}-{self.seed}".replace(" ", "_")

    def cell(self, with_level: bool) -> str:
        """The row this run is averaged into over draws: ``freiburg_a_seq1 night forward``."""
        return " ".join([self.recording.name, self.condition, self.camera] + ([self.level] if with_level else []))


@dataclasses.dataclass(frozen=True)
class SuiteResult:
    """What a suite wrote and measured."""

    payload: dict[str, Any]  # the content of suite.json
    json_path: Path
    markdown_path: Path
    run_dirs: tuple[Path, ...]
    ran: int  # runs computed now (the others were complete already)


def _fail(spec_path: Path, message: str) -> InputError:
    return InputError(f"{spec_path}: {message}")


def _list_of(spec_path: Path, data: Mapping[str, Any], key: str, kind: type, default: Sequence[Any] = ()
             ) -> tuple[Any, ...]:
    value = data.get(key, list(default))
    if isinstance(value, (str, int)) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, kind) and not isinstance(v, bool) for v in value):
        raise _fail(spec_path, f"{key} must be a list of {kind.__name__}s")
    return tuple(value)


def _choices(spec_path: Path, key: str, values: tuple[str, ...], allowed: Sequence[str]) -> tuple[str, ...]:
    if not values:
        raise _fail(spec_path, f"{key} is empty")
    bad = [v for v in values if v not in allowed]
    if bad:
        raise _fail(spec_path, f"{key}: {bad[0]!r} is not one of {', '.join(allowed)}")
    return values


def _recording_name(folder: Path) -> str:
    """``cold-freiburg_part_a_seq1_cloudy1`` → ``freiburg_a_seq1``; other folders keep their name."""
    name = folder.name.removeprefix("cold-")
    parts = name.split("_")
    if len(parts) >= 4 and parts[1] == "part" and parts[3].startswith("seq"):
        return f"{parts[0]}_{parts[2]}_{parts[3]}"
    return name


def _read_recording(spec_path: Path, entry: object, data_root: Path) -> Recording:
    """One entry of ``recordings``: a trajectory path, or ``{trajectory|dataset: PATH, name: WORD, set: [..]}``."""
    if isinstance(entry, str):
        entry = {"trajectory": entry}
    if not isinstance(entry, dict):
        raise _fail(spec_path, f"a recording must be a path or a mapping, got {entry!r}")
    unknown = sorted(set(entry) - _RECORDING_KEYS)
    if unknown:
        known = ", ".join(sorted(_RECORDING_KEYS))
        raise _fail(spec_path, f"unknown key {unknown[0]!r} in a recording (known: {known})")
    if ("trajectory" in entry) == ("dataset" in entry):
        raise _fail(spec_path, f"a recording needs exactly one of trajectory or dataset, got {entry!r}")
    rendered = "trajectory" in entry
    raw = entry["trajectory" if rendered else "dataset"]
    if not isinstance(raw, str):
        raise _fail(spec_path, f"a recording's path must be text, got {raw!r}")
    path = (data_root / raw).resolve()
    present = (path / "localization" / "places.lst").is_file() if rendered else path.is_dir()
    if not present:
        why = f"{path}: no localization/places.lst" if rendered else str(path)
        raise _fail(spec_path, f"recording {raw!r} does not exist ({why})")
    name = entry.get("name", _recording_name(path))
    if not isinstance(name, str) or not name or any(c in name for c in "/ \\"):
        raise _fail(spec_path, f"a recording's name must be a word, got {name!r}")
    overrides = entry.get("set", [])
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise _fail(spec_path, f"a recording's set must be a list of key=value overrides, got {overrides!r}")
    return Recording(name, path, rendered, tuple(overrides))


def _read_recordings(spec_path: Path, entries: object, data_root: Path) -> tuple[Recording, ...]:
    if not isinstance(entries, list) or not entries:
        raise _fail(spec_path, "recordings must be a non-empty list")
    out = [_read_recording(spec_path, entry, data_root) for entry in entries]
    names = [r.name for r in out]
    duplicate = next((n for n in names if names.count(n) > 1), None)
    if duplicate is not None:
        raise _fail(spec_path, f"two recordings are named {duplicate!r}; give one a name:")
    return tuple(out)


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such suite spec") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise InputError(f"{path}: not a readable YAML suite spec ({type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise _fail(path, "a suite spec is a mapping of keys")
    unknown = sorted(set(data) - _SPEC_KEYS)
    if unknown:
        raise _fail(path, f"unknown key {unknown[0]!r} (known: {', '.join(sorted(_SPEC_KEYS))})")
    return data


def _read_levels(path: Path, data: Mapping[str, Any]) -> tuple[str, ...]:
    default = [str(load_config()["simulate"]["odometry_noise"])]
    return _choices(path, "odometry_noise", _list_of(path, data, "odometry_noise", str, default), ODOMETRY_LEVELS)


def _read_evaluation_inputs(path: Path, data: Mapping[str, Any], here: Path) -> tuple[Path | None, tuple[Path, ...]]:
    """The ``queries`` file and the ``vpr`` sets, which must exist."""
    queries = data.get("queries")
    if queries is not None:
        queries = (here / str(queries)).resolve()
        if not queries.is_file():
            raise _fail(path, f"queries file {data['queries']!r} does not exist")
    vpr = tuple((here / p).resolve() for p in _list_of(path, data, "vpr", str))
    missing_vpr = next((p for p in vpr if not p.is_dir()), None)
    if missing_vpr is not None:
        raise _fail(path, f"VPR set {missing_vpr} does not exist")
    return queries, vpr


def _read_scalars(path: Path, data: Mapping[str, Any]) -> tuple[str, int, tuple[int, ...]]:
    """``name``, ``segments_tolerance`` and ``draws``."""
    name = data.get("name", path.stem)
    if not isinstance(name, str):
        raise _fail(path, "name must be text")
    tolerance = data.get("segments_tolerance", 5)
    if not isinstance(tolerance, int) or isinstance(tolerance, bool) or tolerance < 0:
        raise _fail(path, "segments_tolerance must be a whole number of frames ≥ 0")
    draws = _list_of(path, data, "draws", int, [17])
    if not draws:
        raise _fail(path, "draws is empty")
    return name, tolerance, draws


def load_spec(path: Path) -> SuiteSpec:
    """Read and validate a suite spec: unknown keys, missing recordings and bad values are refused."""
    path = Path(path)
    data = _read_yaml(path)
    here = path.resolve().parent
    recordings = _read_recordings(path, data.get("recordings"), here / str(data.get("data_root", ".")))
    conditions = _choices(path, "conditions", _list_of(path, data, "conditions", str, ["cloudy"]), CONDITIONS)
    cameras = _choices(path, "cameras", _list_of(path, data, "cameras", str, ["forward"]), CAMERAS)
    levels = _read_levels(path, data)
    name, tolerance, draws = _read_scalars(path, data)
    queries, vpr = _read_evaluation_inputs(path, data, here)
    config = _list_of(path, data, "config", str)
    overrides = _list_of(path, data, "set", str)
    identity = {
        "recordings": [[r.name, r.rendered, *([list(r.overrides)] if r.overrides else [])] for r in recordings],
        "conditions": list(conditions),
        "cameras": list(cameras), "odometry_noise": list(levels), "draws": list(draws), "config": list(config),
        "set": list(overrides), "queries": None if queries is None else Path(queries).name,
        "vpr": [p.name for p in vpr], "segments_tolerance": tolerance,
    }
    spec_id = json_sha256(identity)[:16]
    cache = data.get("cache")
    spec = SuiteSpec(path=path, name=name, recordings=recordings, conditions=conditions, cameras=cameras,
                     odometry_noise=levels, draws=draws, config=config, overrides=overrides, queries=queries,
                     vpr=vpr, cache=None if cache is None else (here / str(cache)).resolve(),
                     segments_tolerance=tolerance, spec_id=spec_id)
    plan_runs(spec)  # every configuration resolves (bad keys fail here, before anything is written)
    return spec


def _run_config(spec: SuiteSpec, camera: str, condition: str | None, level: str, seed: int,
                recording: Recording | None = None) -> dict[str, dict[str, Any]]:
    extra = [*(() if recording is None else recording.overrides), f"simulate.odometry_seed={seed}"]
    if condition is not None:
        extra.append(f"simulate.condition={condition}")
    extra.append(f"simulate.odometry_noise={level}")
    return load_config([*_CAMERA_PRESET[camera], *spec.config], [*spec.overrides, *extra])


def plan_runs(spec: SuiteSpec) -> list[RunPlan]:
    """Every run of ``spec``, its configuration resolved and checked."""
    plans: list[RunPlan] = []
    # draws outermost: a suite stopped early has every recording of the first draws, not all draws of a few
    for draw, seed in enumerate(spec.draws):
        for recording in spec.recordings:
            if not recording.rendered and draw > 0:
                continue  # a recorded dataset's images and odometry are what they are: one run per camera
            conditions: Sequence[str | None] = spec.conditions if recording.rendered else (None,)
            levels = spec.odometry_noise if recording.rendered else spec.odometry_noise[:1]
            for condition in conditions:
                for camera in spec.cameras:
                    for level in levels:
                        config = _run_config(spec, camera, condition, level, seed, recording)
                        section(config, "simulate", SimulateConfig)
                        section(config, "query", QueryConfig)
                        plans.append(RunPlan(recording, condition or "as_recorded", camera, level, seed, config))
    return plans


def _tree_hashes(folder: Path) -> dict[str, str]:
    """SHA-256 of every file under ``folder`` (a COLD trajectory folder is small: lists and a floor plan)."""
    return {p.relative_to(folder).as_posix(): file_sha256(p) for p in sorted(folder.rglob("*")) if p.is_file()}


def render_key(plan: RunPlan, trajectory_hashes: Mapping[str, str]) -> str:
    """The cache key of a run's render: the trajectory's files and the simulate section, workers and the
    odometry keys aside. A render's images do not depend on its odometry, so every level and draw of one
    recording, condition and camera shares one render (``simulate`` redraws its ``odom.tdf`` for each run,
    in place) and one set of descriptors (:class:`~vtslam_cli.stages.descriptor_cache.DescriptorCache`)."""
    ignored = {"workers", *simulate_stage.ODOMETRY_KEYS}
    simulate = {k: v for k, v in plan.config["simulate"].items() if k not in ignored}
    return json_sha256({"trajectory": dict(trajectory_hashes), "simulate": simulate, "format": _FORMAT})


def _render_folder(plan: RunPlan, cache: Path, hashes: Mapping[str, str]) -> Path:
    """Where the cache keeps the rendered sequence of ``plan`` (one folder for every level and draw)."""
    key = render_key(plan, hashes)
    return cache / "renders" / f"{plan.recording.name}-{plan.condition}-{plan.camera}-{key[:16]}"


def _render(plan: RunPlan, folder: Path, progress: ProgressFn) -> Path:
    """The rendered sequence of ``plan`` in ``folder``: from the cache, or rendered into it now; an up-to-date
    render gets only the draw's odometry."""
    conf = section(plan.config, "simulate", SimulateConfig)
    simulate_stage.run(conf, folder, trajectory=plan.recording.path, progress=progress)
    return folder


@contextlib.contextmanager
def render_lock(folder: Path) -> Iterator[None]:
    """Hold the cached render ``folder`` for one run, from its odometry redraw until the run has read it.

    Every level and draw of a recording shares one render and redraws its ``odom.tdf`` in place: a second
    suite on the same cache could otherwise redraw it between this run's redraw and its read (and its
    temporary files once stopped one). Another holder makes this wait. An advisory ``flock`` on
    ``CACHE/.locks/NAME.lock``; where the platform has none (Windows), nothing is held.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - POSIX only
        yield
        return
    locks = folder.parent.with_name(".locks")
    locks.mkdir(parents=True, exist_ok=True)
    with open(locks / f"{folder.name}.lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _evaluate_run(plan: RunPlan, spec: SuiteSpec, run_dir: Path) -> dict[str, Any]:
    """Every ``evaluate`` of one run: segments, map and (with a query file) queries, as JSON payloads."""
    out: dict[str, Any] = {
        "segments": segment_stage.evaluate(run_dir, tolerance=spec.segments_tolerance).as_dict(),
        "map": evaluate_map.evaluate(run_dir).as_dict(),
    }
    if spec.queries is not None:
        engine = QueryEngine(load_semantic_map(run_dir), section(plan.config, "query", QueryConfig))
        results = engine.evaluate(read_queries(spec.queries))
        out["query"] = {lang: {k: v for k, v in dataclasses.asdict(r).items() if k != "curve"}
                        for lang, r in results.items()}
        labels = label_stage.evaluate_semantic_map(engine.map).as_dict()
        out["labels"] = {k: v for k, v in labels.items() if k != "confusion"}
    return out


def _figures(evaluation: Mapping[str, Any]) -> dict[str, float | None]:
    figures: dict[str, float | None] = {}
    for stage, payload in evaluation.items():
        figures.update(flatten_figures(stage, payload))
    return figures


def _run_key(plan: RunPlan, spec: SuiteSpec, source: str) -> str:
    """What a run's results depend on: its source, its whole configuration and the query file."""
    return json_sha256({"source": source, "config": plan.config, "format": _FORMAT, "evaluation": _EVALUATION,
                        "k": spec.segments_tolerance,
                        "queries": None if spec.queries is None else file_sha256(spec.queries)})


def _read_done(run_dir: Path, key: str) -> dict[str, Any] | None:
    """The evaluation of a completed run whose marker carries ``key``, else None."""
    try:
        marker = json.loads((run_dir / _DONE).read_text(encoding="utf-8"))
        evaluation = read_evaluation(run_dir)
    except (OSError, ValueError, InputError):
        return None
    return evaluation if marker.get("key") == key else None


def read_evaluation(run_dir: Path) -> dict[str, Any]:
    """The figures a suite saved in ``run_dir`` (:data:`EVALUATION_FILE`); unreadable: an InputError naming it."""
    path = Path(run_dir) / EVALUATION_FILE
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise InputError(f"{path}: unreadable; delete it or rerun the suite") from None


def _vpr(spec: SuiteSpec, report_dir: Path, progress: ProgressFn) -> dict[str, dict[str, float | None]]:
    """``evaluate vpr`` of each listed set with each camera's encoder; cached under ``REPORT/vpr/``."""
    out: dict[str, dict[str, float | None]] = {}
    for dataset in spec.vpr:
        for camera in spec.cameras:
            config = _run_config(spec, camera, None, spec.odometry_noise[0], spec.draws[0])
            embed_conf, vpr_conf = section(config, "embed", EmbedConfig), section(config, "vpr", VprConfig)
            key = json_sha256({"embed": config["embed"], "vpr": config["vpr"], "set": _tree_hashes(dataset)})
            path = report_dir / "vpr" / f"{dataset.name}-{camera}.json"
            cached: dict[str, Any] | None = None
            if path.is_file():
                cached = json.loads(path.read_text(encoding="utf-8"))
            if cached is None or cached.get("key") != key:
                metrics = vpr_stage.evaluate(embed_conf, vpr_conf, dataset, progress=progress).metrics
                figures = {f"recall_at_{k}": v for k, v in metrics.recall_at_k.items()}
                figures["pr_auc"] = metrics.pr_auc
                figures["recall_at_100_precision"] = metrics.recall_at_100_precision
                cached = {"key": key, "figures": flatten_figures("vpr", figures)}
                write_json(path, cached)
            out[f"{dataset.name} {camera}"] = cached["figures"]
    return out


def run(
    spec: SuiteSpec,
    report_dir: Path,
    *,
    progress: ProgressFn = no_progress,
    step_progress: pipeline.ProgressFactory | None = None,
    on_run_done: Callable[[Path], None] | None = None,
) -> SuiteResult:
    """Render, run and evaluate every run of ``spec`` into ``report_dir``; completed runs are reused.

    Args:
        spec: a validated spec (``load_spec``).
        report_dir: the report folder (``runs/<id>/`` per run, ``suite.json``, ``suite.md``).
        progress: called with (runs done, runs in all, run id).
        step_progress: the pipeline's progress display per step (None: none).
        on_run_done: called with each run folder once its evaluation is written (the CLI writes its report).
    """
    report_dir = Path(report_dir)
    plans = plan_runs(spec)
    cache = spec.cache_dir(report_dir)
    started = time.perf_counter()
    hashes = {r.name: _tree_hashes(r.path) for r in spec.recordings if r.rendered}
    runs: list[dict[str, Any]] = []
    run_dirs: list[Path] = []
    ran = 0
    for i, plan in enumerate(plans):
        progress(i, len(plans), plan.run_id)
        run_dir = report_dir / "runs" / plan.run_id
        source = (render_key(plan, hashes[plan.recording.name]) if plan.recording.rendered
                  else str(plan.recording.path))
        key = _run_key(plan, spec, source)
        evaluation = _read_done(run_dir, key)
        seconds = None
        if evaluation is None:
            t0 = time.perf_counter()
            dataset, kept = plan.recording.path, None
            folder = _render_folder(plan, cache, hashes[plan.recording.name]) if plan.recording.rendered else None
            with nullcontext() if folder is None else render_lock(folder):
                if folder is not None:
                    with nullcontext(no_progress) if step_progress is None else step_progress("simulate") as bar:
                        dataset = _render(plan, folder, bar)
                    kept = DescriptorCache.of_render(cache, source, section(plan.config, "embed", EmbedConfig))
                pipeline.run(plan.config, dataset, run_dir, progress=step_progress,
                             embed_source=None if kept is None else kept.source())
                if kept is not None:
                    kept.keep(run_dir)
            evaluation = _evaluate_run(plan, spec, run_dir)
            seconds = time.perf_counter() - t0
            write_json(run_dir / EVALUATION_FILE, evaluation)
            if on_run_done is not None:
                on_run_done(run_dir)
            write_json(run_dir / _DONE, {"key": key, "seconds": seconds, "format": _FORMAT})
            ran += 1
        else:
            marker = json.loads((run_dir / _DONE).read_text(encoding="utf-8"))
            seconds = marker.get("seconds")
        runs.append({"id": plan.run_id, "recording": plan.recording.name, "condition": plan.condition,
                     "camera": plan.camera, "odometry_noise": plan.level, "seed": plan.seed,
                     "run_dir": f"runs/{plan.run_id}", "seconds": seconds, "figures": _figures(evaluation)})
        run_dirs.append(run_dir)
    progress(len(plans), len(plans), "")
    vpr: dict[str, dict[str, float | None]] = {}
    if spec.vpr:
        with nullcontext(no_progress) if step_progress is None else step_progress("evaluate vpr") as bar:
            vpr = _vpr(spec, report_dir, bar)
    payload = _payload(spec, plans, runs, vpr, time.perf_counter() - started)
    json_path = write_json(report_dir / "suite.json", payload)
    markdown_path = report_dir / "suite.md"
    _write_text(markdown_path, markdown(payload))
    return SuiteResult(payload, json_path, markdown_path, tuple(run_dirs), ran)


def _write_text(path: Path, text: str) -> Path:
    """Write text atomically (``suite.md``)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def _payload(spec: SuiteSpec, plans: Sequence[RunPlan], runs: Sequence[Mapping[str, Any]],
             vpr: Mapping[str, Mapping[str, float | None]], wall_s: float) -> dict[str, Any]:
    with_level = len(spec.odometry_noise) > 1
    cells: dict[str, list[Mapping[str, float | None]]] = {}
    groups: dict[str, list[Mapping[str, float | None]]] = {}
    for plan, record in zip(plans, runs, strict=True):
        cells.setdefault(plan.cell(with_level), []).append(record["figures"])
        level = [plan.level] if with_level else []
        for group in (" ".join(["all", plan.camera, *level]), " ".join([plan.condition, plan.camera, *level])):
            groups.setdefault(group, []).append(record["figures"])
    return {
        "format": _FORMAT,
        "spec": {"name": spec.name, "id": spec.spec_id, "path": str(spec.path)},
        "wall_s": wall_s,  # of this invocation (completed runs are reused)
        "run_seconds_total": sum(r["seconds"] or 0.0 for r in runs),  # every run's own time, when it ran
        "runs": list(runs),
        "recordings": {cell: summarise(figures) for cell, figures in cells.items()},
        "groups": {group: summarise(figures) for group, figures in groups.items()},
        "vpr": {name: dict(figures) for name, figures in vpr.items()},
    }


def _cell(stats: Mapping[str, float | None] | None, figure: str) -> str:
    if stats is None or stats.get("mean") is None:
        return "—"
    mean, worst = stats["mean"], stats.get("worst")
    if worst is None or int(stats.get("n") or 0) < 2:
        return f"{mean:.3g}"
    return f"{mean:.3g} ({worst:.3g})"


def markdown(payload: Mapping[str, Any]) -> str:
    """``suite.md``: the group table (mean, worst in brackets), the recording table and VPR."""
    spec = payload["spec"]
    lines = [f"# Suite {spec['name']} ({spec['id']})", "",
             f"{len(payload['runs'])} runs; {payload['run_seconds_total']:.0f} s of run time in all, "
             f"{payload['wall_s']:.0f} s wall time for this invocation (completed runs are reused). "
             "Each cell: mean over the runs (worst in brackets; worst respects each measure's direction).", ""]
    for title, table in (("Groups (over recordings, conditions and draws)", payload["groups"]),
                         ("Recordings (over draws)", payload["recordings"])):
        names = list(table)
        lines += [f"## {title}", "", "| figure | better | " + " | ".join(names) + " |",
                  "|---|---|" + "---|" * len(names)]
        for figure in HEADLINE:
            if not any(figure in table[n] for n in names):
                continue
            lines.append(f"| {figure} | {direction_of(figure).value} | "
                         + " | ".join(_cell(table[n].get(figure), figure) for n in names) + " |")
        lines.append("")
    if payload["vpr"]:
        names = list(payload["vpr"])
        figures = sorted({f for n in names for f in payload["vpr"][n]})
        lines += ["## Place recognition (evaluate vpr)", "", "| figure | " + " | ".join(names) + " |",
                  "|---|" + "---|" * len(names)]
        for figure in figures:
            values = [payload["vpr"][n].get(figure) for n in names]
            lines.append(f"| {figure} | " + " | ".join("—" if v is None else f"{v:.3f}" for v in values) + " |")
        lines.append("")
    lines += ["## Runs", "", "| run | seconds | " + " | ".join(HEADLINE) + " |", "|---|---|" + "---|" * len(HEADLINE)]
    for record in payload["runs"]:
        values = [record["figures"].get(f) for f in HEADLINE]
        seconds = record.get("seconds")
        lines.append(f"| {record['id']} | {'—' if seconds is None else f'{seconds:.0f}'} | "
                     + " | ".join("—" if v is None else f"{v:.3g}" for v in values) + " |")
    return "\n".join(lines) + "\n"


def load_baseline(path: Path, spec: SuiteSpec) -> dict[str, Any]:
    """A baseline ``suite.json`` of the same spec (another spec's is refused)."""
    try:
        payload = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such baseline") from None
    except (OSError, ValueError):
        raise InputError(f"{path}: not a suite.json") from None
    if not isinstance(payload, dict) or "spec" not in payload or "recordings" not in payload:
        raise InputError(f"{path}: not a suite.json (no spec or recordings)")
    if payload.get("format") != _FORMAT:
        raise InputError(f"{path}: a suite.json of format {payload.get('format')}, this version writes {_FORMAT}")
    theirs = payload["spec"].get("id")
    if theirs != spec.spec_id:
        raise InputError(f"{path}: a baseline of another spec ({payload['spec'].get('name')!r} {theirs}, this is "
                         f"{spec.name!r} {spec.spec_id}); regenerate it with this spec")
    return payload


def load_tolerance(path: Path) -> Tolerance:
    """A tolerance file: ``default: 0.05`` and optional ``measures: {lc_recall: 0.1, map.ate_opt_m: 0.5}``."""
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such tolerance file") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        raise InputError(f"{path}: not a readable YAML tolerance file") from None
    if not isinstance(data, dict) or set(data) - {"default", "measures"}:
        raise InputError(f"{path}: a tolerance file holds only default and measures")
    measures = data.get("measures") or {}

    def amount(value: object, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise InputError(f"{path}: {where} must be a number ≥ 0, got {value!r}")
        return float(value)

    if not isinstance(measures, dict):
        raise InputError(f"{path}: measures must map figure names to tolerances")
    return Tolerance(amount(data.get("default", 0.05), "default"),
                     {str(k): amount(v, str(k)) for k, v in measures.items()})


def compare_to_baseline(baseline: Mapping[str, Any], current: Mapping[str, Any], tolerance: Tolerance
                        ) -> list[Change]:
    """Regressions and improvements, per recording (mean over draws) and per group (mean and worst)."""
    rows = [*((row, s) for row, s in current["recordings"].items())]
    before_rows = [*((row, s) for row, s in baseline["recordings"].items())]
    for name in ("groups",):
        for statistic in ("mean", "worst"):
            rows += [(f"{row} ({statistic})", {f: {"mean": v.get(statistic)} for f, v in s.items()})
                     for row, s in current[name].items()]
            before_rows += [(f"{row} ({statistic})", {f: {"mean": v.get(statistic)} for f, v in s.items()})
                            for row, s in baseline[name].items()]
    rows += [(row, {f: {"mean": v} for f, v in figures.items()}) for row, figures in current.get("vpr", {}).items()]
    before_rows += [(row, {f: {"mean": v} for f, v in figures.items()})
                    for row, figures in baseline.get("vpr", {}).items()]
    return compare(rows_of(before_rows), rows_of(rows), tolerance)
