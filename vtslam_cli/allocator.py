"""Keep freed memory in the process for reuse, so that torch's CPU work stops paying the kernel for it.

A forward pass of the default encoder on a batch of 16 images at 256 px allocates activations of up to
134 MB and frees them again. glibc serves blocks above its mmap threshold (at most 32 MiB, raised
only as large blocks are freed) with fresh ``mmap`` calls, and returns the free top of its heap to the
kernel beyond the trim threshold; every batch then faults its pages in again, each zeroed by the kernel.
On the 2-core development machine that was half of ``vtslam embed``'s CPU time (22 s of system time
beside 22 s of user time on 240 frames); raising both thresholds made the stage 2–2.5× faster for
about 0.2 GB more peak memory. PyTorch's own CPU-performance guidance makes the same point with
jemalloc or tcmalloc; this needs neither.
"""

from __future__ import annotations

import ctypes
import platform

#: Blocks smaller than this come from the heap, where freed ones are reused (a C ``int``).
MMAP_THRESHOLD_BYTES = 1 << 30
#: Free memory at the top of the heap beyond this goes back to the kernel (a C ``int``).
TRIM_THRESHOLD_BYTES = 1 << 30

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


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
