import json
from pathlib import Path

import pytest

from tests.support.embed_data import make_vpr_dataset
from vtslam_cli.errors import InputError
from vtslam_cli.io.vpr_dataset import read_vpr_dataset


def test_reads_in_name_order(tmp_path: Path) -> None:
    data = read_vpr_dataset(make_vpr_dataset(tmp_path / "vpr", n=5))
    assert [p.name for p in data.references] == [f"{i:07d}.jpg" for i in range(5)]
    assert len(data.queries) == 5 and data.true_references[0] == [0, 1] and data.true_references[4] == [3, 4]


def test_corridor(shared_dir: Path) -> None:
    root = shared_dir / "data" / "vpr-corridor"
    if not root.is_dir():
        pytest.skip("vpr-corridor is not present")
    data = read_vpr_dataset(root)
    assert len(data.references) == len(data.queries) == 111
    assert data.true_references[50] == [48, 49, 50, 51, 52]


@pytest.mark.parametrize(("case", "match"), [
    ("no-folder", "not found"), ("no-query", "query"), ("no-truth", "ground truth not found"),
    ("bad-truth", "query_to_ref_matches"), ("out-of-range", "outside"),
])
def test_bad_folders(tmp_path: Path, case: str, match: str) -> None:
    root = tmp_path / "vpr"
    if case != "no-folder":
        make_vpr_dataset(root, n=3)
    truth = root / "ground_truth.json"
    if case == "no-query":
        for p in (root / "query").iterdir():
            p.unlink()
    elif case == "no-truth":
        truth.unlink()
    elif case == "bad-truth":
        truth.write_text(json.dumps({"matches": []}))
    elif case == "out-of-range":
        truth.write_text(json.dumps({"query_to_ref_matches": {"0": [7]}}))
    with pytest.raises(InputError, match=match):
        read_vpr_dataset(root)
