"""The C allocator's settings for a process that holds map-sized arrays.

glibc serves an allocation above its mmap threshold (128 KiB at first) from a fresh
mapping, returned to the system on free; but after such a block is freed it raises the
threshold to that block's size, so from then on map-sized arrays (8 MB for a 1000x1000
float64 map) come from the heap, whose free space is returned only from its top. A
scene's generation and the first plans free tens of MB there that then stay resident:
an agent on a 1000x1000 map peaked at 213 MB (`benchmarks/scale.py`, 3 vehicles, 30 s).

:func:`tune_allocator` fixes the threshold at 4 MiB (map-sized arrays are mapped and
unmapped; the tree's sub-MB temporaries stay on the fast heap) and the heap's trim
threshold at 8 MiB (with a fixed mmap threshold glibc would otherwise trim at 128 KiB
and fault those temporaries in again at every step: the tree took 16% longer). Measured
on the same run: 200 MB, tree time unchanged. Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util

#: mallopt(3) parameter numbers (malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 4 << 20
TRIM_THRESHOLD_BYTES = 8 << 20


def tune_allocator() -> bool:
    """Set both thresholds; False where there is no glibc ``mallopt`` (or it refused)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and \
        bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
