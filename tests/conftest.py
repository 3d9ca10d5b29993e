"""Shared fixtures: the ../shared data (skipped when absent) and small synthetic datasets."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.support.shared_data import COLD, SHARED
from vtslam_cli.allocator import retain_freed_memory

retain_freed_memory()  # as every vtslam command does: the torch-heavy tests run twice as fast


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """``../shared``; the test is skipped when it is absent."""
    if not SHARED.is_dir():
        pytest.skip("../shared is not present")
    return SHARED


@pytest.fixture(scope="session")
def cold_dir(shared_dir: Path) -> Path:
    """``../shared/data/cold``; skipped when absent."""
    if not COLD.is_dir():
        pytest.skip("../shared/data/cold is not present")
    return COLD


@pytest.fixture(scope="session")
def sim_office(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small rendered office sequence (COLD layout, ~600 frames, 160×120, cloudy; see tests/support/simdata.py)."""
    from tests.support.simdata import render_sim_office

    return render_sim_office(tmp_path_factory.mktemp("sim") / "office_cloudy")


@pytest.fixture(scope="session")
def sim_office_revisit(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same office on another route, sunny, with independent odometry noise (tests/support/simdata.py)."""
    from tests.support.simdata import SIM_REVISIT_SETTINGS, render_sim_office

    return render_sim_office(tmp_path_factory.mktemp("sim") / "office_sunny", *SIM_REVISIT_SETTINGS)


@pytest.fixture(scope="session")
def sim_office_run(sim_office: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder of ``sim_office``: ``frames.parquet`` + ``descriptors.npz`` of the default ``embed:`` config."""
    from vtslam_cli.core.appearance.embed import EmbedConfig
    from vtslam_cli.io.config import load_config, section
    from vtslam_cli.stages import embed, frames

    run = tmp_path_factory.mktemp("sim_run") / "office_cloudy"
    frames.run(sim_office, run)
    embed.run(section(load_config(), "embed", EmbedConfig), run)
    return run
