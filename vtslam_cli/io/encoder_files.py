"""Image encoders whose weights are artefacts: a ``trained:DIR`` model's manifest, read by the one reader.

:mod:`vtslam_cli.models.encoders` holds the registry but reads no artefacts (the models layer sits below io).
The stages load every encoder through :func:`load_encoder` and :func:`encoder_identity` here: a
``trained:DIR`` name is first read with :func:`read_trained_model` (``read_manifest``: the manifest's kind,
version and types, the model's checksum), then handed to the registry; any other name goes straight to it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import manifest_path, read_manifest
from vtslam_cli.io.schemas import TRAINED_MODEL
from vtslam_cli.models import encoders
from vtslam_cli.models.encoders import TRAINED_PREFIX, Encoder, TrainedModel

__all__ = ["encoder_identity", "load_encoder", "read_trained_model"]


def read_trained_model(name: str) -> TrainedModel:
    """The model a ``trained:DIR`` encoder name stands for, from its manifest (refused, naming the encoder,
    when the folder holds no model, the manifest is unreadable or malformed, or the model was modified)."""
    folder = Path(name[len(TRAINED_PREFIX) :]).expanduser()
    model = TRAINED_MODEL.path(folder)
    if not model.is_file() or not manifest_path(model).is_file():
        raise InputError(f"encoder {name!r}: {folder} holds no model.pt with its manifest "
                         "(write one with vtslam train)")
    try:
        manifest = read_manifest(model, TRAINED_MODEL.name, TRAINED_MODEL.schema_version)
    except ArtefactError as exc:
        raise InputError(f"encoder {name!r}: {exc}") from None
    extra = manifest.extra
    try:
        trained = TrainedModel(
            folder=folder,
            model=model,
            checksum=manifest.sha256,
            input_size=(int(extra["input_size"][0]), int(extra["input_size"][1])),
            mean=[float(v) for v in extra["mean"]],
            std=[float(v) for v in extra["std"]],
            dim=int(extra["dim"]),
        )
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise InputError(f"encoder {name!r}: unreadable {manifest_path(model).name} "
                         f"({type(exc).__name__}: {exc})") from None
    if len(trained.mean) != 3 or len(trained.std) != 3 or min(trained.input_size) < 1 or trained.dim < 1:
        raise InputError(f"encoder {name!r}: {manifest_path(model).name} has a malformed input_size, mean, std or dim")
    return trained


def _resolved(name: str) -> TrainedModel | None:
    return read_trained_model(name) if name.startswith(TRAINED_PREFIX) else None


def encoder_identity(name: str, **options: Any) -> str:
    """:func:`vtslam_cli.models.encoders.encoder_identity`, a ``trained:`` model read from its manifest first."""
    return encoders.encoder_identity(name, trained=_resolved(name), **options)


def load_encoder(name: str, **options: Any) -> Encoder:
    """:func:`vtslam_cli.models.encoders.load_encoder`, a ``trained:`` model read from its manifest first."""
    return encoders.load_encoder(name, trained=_resolved(name), **options)
