"""Where ../shared's data lies, and which COLD sequences it holds (empty when it is absent)."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared"
COLD = SHARED / "data" / "cold"
COLD_SEQUENCES = sorted(p.name for p in COLD.iterdir()) if COLD.is_dir() else []
COLD_PART_A_WITH_FLOORPLAN = [s for s in COLD_SEQUENCES if (COLD / s / "floorplan").is_dir()]
