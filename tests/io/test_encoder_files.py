"""io.encoder_files: a trained: model read from its manifest by the artefact reader, then loaded by the registry."""

import json
from pathlib import Path

import numpy as np
import pytest

from tests.support.embed_data import make_trained_dir, textured_image
from vtslam_cli.errors import InputError
from vtslam_cli.io.encoder_files import encoder_identity, load_encoder


class TestTrained:
    def test_loads_with_its_input_size(self, tmp_path: Path) -> None:
        folder = make_trained_dir(tmp_path / "model")
        encoder = load_encoder(f"trained:{folder}")
        assert encoder.dim == 8 and encoder.identity.startswith("trained:model@")
        wide = encoder.preprocess(textured_image(0, (60, 120)))  # 2:1 image, 4:3 model: cropped, not stretched
        assert wide.shape == (3, 30, 40)
        out = encoder.forward(np.stack([wide, encoder.preprocess(textured_image(1))]))
        assert out.shape == (2, 8) and np.allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-5)

    def test_modified_model_is_refused(self, tmp_path: Path) -> None:
        folder = make_trained_dir(tmp_path / "model")
        with open(folder / "model.pt", "ab") as handle:
            handle.write(b"x")
        with pytest.raises(InputError, match="checksum"):
            load_encoder(f"trained:{folder}")

    def test_dim_must_match(self, tmp_path: Path) -> None:
        folder = make_trained_dir(tmp_path / "model")
        manifest = json.loads((folder / "model.manifest.json").read_text())
        manifest["extra"]["dim"] = 16
        (folder / "model.manifest.json").write_text(json.dumps(manifest))
        with pytest.raises(InputError, match="16"):
            load_encoder(f"trained:{folder}")

    @pytest.mark.parametrize("case", ["empty", "bad-json", "no-extra"])
    def test_bad_folder(self, tmp_path: Path, case: str) -> None:
        folder = tmp_path / "model"
        if case == "empty":
            folder.mkdir()
        else:
            make_trained_dir(folder)
            text = "{" if case == "bad-json" else json.dumps({"sha256": "0"})
            (folder / "model.manifest.json").write_text(text)
        with pytest.raises(InputError, match="trained:"):
            load_encoder(f"trained:{folder}")

    def test_a_manifest_of_another_artefact_is_refused(self, tmp_path: Path) -> None:
        folder = make_trained_dir(tmp_path / "model")
        manifest = json.loads((folder / "model.manifest.json").read_text())
        manifest["artefact"] = "descriptors"
        (folder / "model.manifest.json").write_text(json.dumps(manifest))
        with pytest.raises(InputError, match="expected 'trained_model'"):
            encoder_identity(f"trained:{folder}")

    def test_identity_names_the_folder_and_the_model_checksum(self, tmp_path: Path) -> None:
        folder = make_trained_dir(tmp_path / "model")
        sha = json.loads((folder / "model.manifest.json").read_text())["sha256"]
        assert encoder_identity(f"trained:{folder}") == f"trained:model@{sha[:12]}"
        assert load_encoder(f"trained:{folder}").identity == encoder_identity(f"trained:{folder}")
