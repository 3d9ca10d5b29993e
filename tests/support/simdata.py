"""Small rendered sequences for tests: one office, two recordings (see the fixtures in conftest.py).

``sim_office``: office seed 3, 6 rooms on one corridor, 160×120, cloudy, 3 Hz at 0.5 m/s (about 600
frames: every room once, two revisits, back to the start). ``sim_office_revisit``: the same office on
another route (starting at the far end), sunny, independent odometry noise (seed 18).
"""

from __future__ import annotations

from pathlib import Path

from vtslam_cli.core.simulation.simulation import SimulateConfig
from vtslam_cli.io.config import load_config, section
from vtslam_cli.stages import simulate

#: --set overrides of the test office (shared by both recordings).
SIM_OFFICE_SETTINGS: tuple[str, ...] = (
    "simulate.seed=3",
    "simulate.rooms_min=6",
    "simulate.rooms_max=6",
    "simulate.corridors_max=1",
    "simulate.revisits=2",
    "simulate.width=160",
    "simulate.height=120",
    "simulate.speed_m_s=0.5",
    "simulate.turn_rate_rad_s=1.0",
    "simulate.rate_hz=3.0",
)
#: what the second recording changes.
SIM_REVISIT_SETTINGS: tuple[str, ...] = (
    "simulate.route_variant=1",
    "simulate.condition=sunny",
    "simulate.odometry_seed=18",
)


def sim_config(*extra: str) -> SimulateConfig:
    """The simulate section of the test office with ``extra`` overrides."""
    return section(load_config((), (*SIM_OFFICE_SETTINGS, *extra)), "simulate", SimulateConfig)


def render_sim_office(out: Path, *extra: str) -> Path:
    """Render the test office into ``out`` (skips when up to date) and return ``out``."""
    simulate.run(sim_config(*extra), out)
    return out
