"""Keep freed memory in the process for reuse, so that torch's CPU work stops paying the kernel for it.

A forward pass of the default encoder on a batch of 16 images at 256 px allocates activations of up to
134 MB and frees them again. glibc serves blocks above its mmap threshold (at most 32 MiB, raised
only as large blocks are freed) with fresh ``mmap`` calls, and returns the free top of its heap to the
kernel beyond the trim threshold; every batch then faults its pages in again, each zeroed by the kernel.
On the 2-core development machine that was half of ``vtslam embed``'s CPU time (22 s of system time
beside 22 s of user time on 240 frames); raising both thresholds made the stage 2–2.5× faster for
about 0.2 GB more peak memory. PyTorch's own CPU-performance guidance makes the same point with
jemalloc or tcmalloc; this needs neither.

The thresholds help only the threads that allocate from glibc's main arena. Another thread gets an
arena of its own, whose heaps hold at most 64 MiB, so it maps and unmaps every larger block whatever
the thresholds: the encoder called from a second thread ran 2.2× slower (9 s of system time and 2.7M
page faults beside 9 s of user time on 240 frames). Ray Data's actors call their function from such a
thread. A process started with :data:`GLIBC_TUNABLES` in its environment has the main arena only, which
every thread shares; :func:`with_single_arena` adds it to an environment (glibc reads it at start-up, so
it must be set for the processes an executor starts, not from inside them).
"""

from __future__ import annotations

import ctypes
import platform
from collections.abc import Mapping

#: Blocks smaller than this come from the heap, where freed ones are reused (a C ``int``).
MMAP_THRESHOLD_BYTES = 1 << 30
#: Free memory at the top of the heap beyond this goes back to the kernel (a C ``int``).
TRIM_THRESHOLD_BYTES = 1 << 30

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3

#: glibc's start-up setting for one malloc arena, shared by all threads (see the module docstring).
GLIBC_TUNABLES = "glibc.malloc.arena_max=1"


def with_single_arena(environment: Mapping[str, str]) -> dict[str, str]:
    """``environment`` with :data:`GLIBC_TUNABLES` added to the ``GLIBC_TUNABLES`` it may already hold."""
    tunables = [t for t in environment.get("GLIBC_TUNABLES", "").split(":") if t]
    if GLIBC_TUNABLES not in tunables:
        tunables = [t for t in tunables if not t.startswith("glibc.malloc.arena_max=")] + [GLIBC_TUNABLES]
    return {**environment, "GLIBC_TUNABLES": ":".join(tunables)}


def retain_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds for this process; False where the C library is not glibc."""
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    )
