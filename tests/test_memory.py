"""gcs.memory: the allocator's thresholds are set where glibc is the C library."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

from gcs.memory import tune_allocator


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt is glibc's")
def test_the_thresholds_are_set_on_glibc():
    assert tune_allocator() is True


_FREED_ARRAY = """
import sys
import numpy as np
if sys.argv[1] == "tuned":
    from gcs.memory import tune_allocator
    assert tune_allocator()
def rss():
    return int([l for l in open("/proc/self/status") if l.startswith("VmRSS")][0].split()[1])
a = np.ones(1 << 20)
del a  # an 8 MB block mapped and unmapped: untuned glibc raises its threshold to it
before = rss()
a = np.ones((1 << 20) - 4096)
pin = np.ones(1000)  # a small block after it on the heap
del a
print(rss() - before)
"""


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt is glibc's")
@pytest.mark.parametrize(("mode", "kept"), [("untuned", True), ("tuned", False)])
def test_a_freed_map_sized_array_goes_back_to_the_system_only_when_tuned(mode, kept):
    """A map-sized array freed after one of its size was: untuned glibc served it from
    the heap and keeps its 8 MB resident; tuned, it was mapped and is returned."""
    out = subprocess.run([sys.executable, "-c", _FREED_ARRAY, mode], capture_output=True,
                         text=True, check=True)
    grew_kb = int(out.stdout)
    assert (grew_kb > 6000) == kept, grew_kb
