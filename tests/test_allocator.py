"""The allocator policy every vtslam command applies."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

import vtslam_cli.cli.main as cli
from vtslam_cli.allocator import GLIBC_TUNABLES, retain_freed_memory, with_single_arena


def test_applies_on_glibc_and_declines_elsewhere() -> None:
    assert retain_freed_memory() is (platform.system() == "Linux" and platform.libc_ver()[0] == "glibc")


def test_every_command_applies_it(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []
    monkeypatch.setattr(cli, "retain_freed_memory", lambda: calls.append(1) or True)
    assert cli.main(["--help"]) == 0
    assert calls == [1]


def test_single_arena_joins_the_tunables_already_set() -> None:
    assert with_single_arena({})["GLIBC_TUNABLES"] == GLIBC_TUNABLES
    joined = with_single_arena({"GLIBC_TUNABLES": "glibc.malloc.tcache_count=0:glibc.malloc.arena_max=4", "A": "1"})
    assert joined == {"GLIBC_TUNABLES": f"glibc.malloc.tcache_count=0:{GLIBC_TUNABLES}", "A": "1"}
    assert with_single_arena(joined) == joined


_THREAD_FAULTS = """
import resource, threading
import numpy as np, torch
from vtslam_cli.allocator import retain_freed_memory
from vtslam_cli.models.encoders import load_encoder
retain_freed_memory()
torch.set_num_threads(1)
encoder = load_encoder("efficientnet-lite0-spp", short_side_px=128)
batch = np.random.default_rng(0).random((8, 3, 128, 170), dtype=np.float32)
encoder.forward(batch)
def work():
    for _ in range(3):
        encoder.forward(batch)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
thread = threading.Thread(target=work)
thread.start()
thread.join()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's arenas only")
def test_a_second_thread_reuses_freed_blocks_only_with_one_arena() -> None:
    """The encoder called from a second thread, as Ray Data's actors call it: without the single arena every
    forward pass maps its activations afresh and faults each page in again (18,600 faults against 3,700 here,
    880,000 against 28,000 at 256 px), with it the blocks freed are reused as the main thread's are."""
    def faults(environment: dict[str, str]) -> int:
        out = subprocess.run([sys.executable, "-c", _THREAD_FAULTS], env=environment, capture_output=True,
                             text=True, check=True)
        return int(out.stdout.strip())

    plain = {k: v for k, v in os.environ.items() if k != "GLIBC_TUNABLES"}
    assert faults(with_single_arena(plain)) * 3 < faults(plain)
