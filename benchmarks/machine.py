"""Where and how a benchmark ran, for the header of its committed results; and the
paper's search settings the generated benchmark missions fly."""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import TypeVar

import numpy as np
import scipy

T = TypeVar("T")
R = TypeVar("R")

#: the paper's settings (lookahead 5, Vmax 2 m/s, Amax 2 m/s^2, 5 m footprint) as the
#: [search] table of a mission file, for the benchmarks that write their own missions
PAPER_SEARCH_TABLE = """[search]
planner = "lookahead"
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0
"""


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def header(command: str) -> str:
    return "\n".join(
        [
            f"- date: {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
            f"- machine: {cpu_model()}, {os.cpu_count()} logical cores, {platform.system()}",
            f"- python {sys.version.split()[0]}, numpy {np.__version__}, scipy {scipy.__version__}",
            f"- command: `{command}`",
        ]
    )


def single_thread() -> None:
    """Pin BLAS/OpenMP pools to one thread (call before heavy numpy work)."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def command_line(module: str, argv: list[str] | None) -> str:
    """How the benchmark was run, for its header: ``python -m MODULE ARGS``."""
    return " ".join(["python -m", module, *(argv if argv is not None else sys.argv[1:])])


def emit(text: str, out: Path | None) -> None:
    """Write the markdown results to ``out``, or print them."""
    if out:
        out.write_text(text)
    else:
        print(text)


def seed_span(text: str) -> range:
    """An argparse type: ``first:stop`` seed indices (``20:30`` is 20..29)."""
    try:
        first, stop = (int(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected first:stop seed indices (as 20:30), got {text!r}") from None
    if stop <= first:
        raise argparse.ArgumentTypeError(f"expected first < stop, got {text!r}")
    return range(first, stop)


def int_list(text: str) -> list[int]:
    """An argparse type: comma-separated integers (``1,3``)."""
    try:
        return [int(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers (as 1,3), got {text!r}") from None


def fly_all(fn: Callable[[T], R], cases: Sequence[T], jobs: int) -> dict[T, R]:
    """``fn`` of every case in ``jobs`` worker processes, with a progress line on
    stderr (runs done, wall seconds); the results keyed by case."""
    got: dict[T, R] = {}
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(fn, c): c for c in cases}
        for done, fut in enumerate(as_completed(futures), start=1):
            got[futures[fut]] = fut.result()
            print(f"\r{done}/{len(cases)} runs, {time.perf_counter() - t0:.0f} s", end="",
                  file=sys.stderr, flush=True)
    print(file=sys.stderr)
    return got
