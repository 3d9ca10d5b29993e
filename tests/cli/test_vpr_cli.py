import json
from pathlib import Path

import pytest

from tests.support.embed_data import make_vpr_dataset, save_tiny_torchscript
from tests.support.helpers import run_cli
from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.core.evaluation.vpr import VprConfig
from vtslam_cli.io.config import load_config, section
from vtslam_cli.stages.vpr import VprReport, evaluate

#: What the shipped default (efficientnet-lite0-spp, 256 px) reaches on Corridor: R@1 0.964, PR-AUC 0.983.
CORRIDOR_MIN_RECALL_AT_1 = 0.95
CORRIDOR_MIN_PR_AUC = 0.97


@pytest.fixture(scope="module")
def corridor_default(shared_dir: Path) -> VprReport:
    root = shared_dir / "data" / "vpr-corridor"
    if not root.is_dir():
        pytest.skip("../shared/data/vpr-corridor is not present")
    config = load_config()
    return evaluate(section(config, "embed", EmbedConfig), section(config, "vpr", VprConfig), root)


def test_default_encoder_beats_vpr_bench_on_corridor(corridor_default: VprReport) -> None:
    assert corridor_default.encoder.startswith("efficientnet-lite0-spp@")
    assert corridor_default.queries == 111
    assert corridor_default.metrics.recall_at_k[1] >= CORRIDOR_MIN_RECALL_AT_1  # HybridNet 0.90
    assert corridor_default.metrics.pr_auc >= CORRIDOR_MIN_PR_AUC  # AMOSNet 0.95
    assert corridor_default.metrics.recall_at_k[5] >= 0.98


def test_json_and_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dataset = make_vpr_dataset(tmp_path / "vpr", n=6)
    model = save_tiny_torchscript(tmp_path / "tiny.pt")
    args = ["evaluate", "vpr", dataset, "--encoder", f"torchscript:{model}", "--set", "embed.short_side_px=32"]
    result = run_cli(capsys, [*args, "--json", "--sequence-length", "2"])
    assert result.code == 0, result.err
    payload = json.loads(result.out)
    assert payload["queries"] == 6 and payload["dim"] == 8 and payload["sequence_length"] == 2
    assert {"recall_at_1", "recall_at_5", "recall_at_10", "pr_auc", "recall_at_100_precision"} <= set(payload)
    assert 0.0 <= payload["recall_at_1"] <= payload["recall_at_5"] <= 1.0
    table = run_cli(capsys, args)
    assert table.code == 0 and "R@1" in table.out and "this encoder" in table.out


def test_bad_folder_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["evaluate", "vpr", tmp_path / "absent"])
    assert result.code == 2 and "not found" in result.err
