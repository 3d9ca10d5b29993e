import dataclasses
from pathlib import Path

import pytest

from tests.support.semantic_maps import write_world
from vtslam_cli.core.semantics.config import LabelConfig, QueryConfig, QueryMethod
from vtslam_cli.errors import ArtefactError, InputError, NoMatchError
from vtslam_cli.io.config import load_config, section
from vtslam_cli.io.labels_store import read_queries
from vtslam_cli.stages import label as label_stage
from vtslam_cli.stages.query import QueryEngine, load_semantic_map, parse_start

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = write_world(tmp_path_factory.mktemp("world") / "run")
    label_stage.run(dataclasses.replace(section(load_config(), "label", LabelConfig), detector="groundtruth"), run)
    return run


@pytest.fixture(scope="module")
def engine(world: Path) -> QueryEngine:
    return QueryEngine(load_semantic_map(world), section(load_config(), "query", QueryConfig))


def test_answer_english_and_spanish(engine: QueryEngine) -> None:
    for text, category in (("go to the kitchen", "KT"), ("ve a la cocina", "KT"), ("llévame al baño", "TL"),
                           ("take me to the meeting room", "CNR")):
        answer = engine.answer(text)
        assert answer.accepted and answer.matches[0].category == category, text
        assert len(answer.matches) == 3 and answer.matches[0].score >= answer.matches[1].score
    assert not engine.answer("go to the swimming pool").accepted
    with pytest.raises(InputError):
        engine.answer("   ")


def test_starter_queries_meet_the_targets(engine: QueryEngine) -> None:
    """Regression thresholds on the synthetic all-rooms world (groundtruth objects, held-out queries).

    With the Spanish vocabulary (label.languages: [es]) Spanish rejection AUROC went 0.89 → 0.985; accepted
    precision 0.917 → 0.885: "llévame a la sala de terminales" (no terminal room in this world) now scores
    0.68, over min_score, next to the two robotics-lab queries that did before.
    """
    results = engine.evaluate(read_queries(DATA / "queries.yaml"))
    for lang in ("en", "es"):
        assert results[lang].recall_at_1 >= 0.9, lang
        assert results[lang].rejection_auroc >= 0.95, lang
    assert results["all"].rejection_auroc >= 0.95
    assert results["all"].accepted_precision >= 0.88


def test_concepts_beat_the_thesis_sentence_matching(engine: QueryEngine) -> None:
    queries = read_queries(DATA / "queries.yaml")
    sentence = QueryEngine(engine.map, dataclasses.replace(engine.conf, method=QueryMethod.SENTENCE),
                           engine.encoder).evaluate(queries)["all"]
    concepts = engine.evaluate(queries)["all"]
    assert concepts.recall_at_1 > sentence.recall_at_1 and concepts.rejection_auroc > sentence.rejection_auroc


def test_default_min_score_separates_the_calibration_queries(engine: QueryEngine) -> None:
    """query.min_score, fitted on rendered COLD maps (tests/core/test_semantic_cold.py), also holds here.

    Two of the twelve places this world lacks pass it: the sauna and, just above the threshold, the laundry (both score
    at the toilet: its sink and toilet).
    """
    result = engine.evaluate(read_queries(DATA / "queries_calibration.yaml"))["all"]
    assert result.true_accept_rate >= 0.9 and result.false_accept_rate <= 2 / 12


def test_route_from_node_and_position(engine: QueryEngine) -> None:
    graph = engine.map.graph
    result = engine.route("take me to the toilet", str(int(graph.node_id[0])))
    assert result.start == graph.node_id[0]
    assert graph.category[graph.index_of(result.goal)] == "TL"
    assert result.route.nodes[0] == result.start and result.route.nodes[-1] == result.goal
    assert result.route.length_m == pytest.approx(sum(result.route.leg_length_m))
    # two toilets: from the far end of the corridor the nearer one is chosen
    far = engine.route("take me to the toilet", "24.0,0.0")
    assert graph.pose[graph.index_of(far.goal), 0] == pytest.approx(24.0)
    assert far.route.length_m == pytest.approx(2.5)
    with pytest.raises(NoMatchError, match="no place in this map matches"):
        engine.route("go to the swimming pool", "0,0")
    with pytest.raises(InputError):
        engine.route("toilet", "99999")


def test_parse_start() -> None:
    assert parse_start("12") == (12, None)
    assert parse_start("1.5, -2") == (None, (1.5, -2.0))
    for bad in ("a", "1,2,3", "x,y", "nan,0", "0,inf", "-inf,1"):
        with pytest.raises(InputError):
            parse_start(bad)


def test_labels_of_another_graph_are_refused(world: Path, tmp_path: Path) -> None:
    other = write_world(tmp_path / "other", rooms=("KT", "TL"))
    for name in ("labels.parquet", "labels.manifest.json", "label_embeddings.npz", "label_embeddings.manifest.json"):
        (other / name).write_bytes((world / name).read_bytes())
    with pytest.raises(ArtefactError):
        load_semantic_map(other)
    with pytest.raises(ArtefactError, match="vtslam label"):
        load_semantic_map(tmp_path)
