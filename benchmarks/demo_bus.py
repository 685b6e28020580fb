"""The demo's run time on the Zenoh bus (its default) against the in-memory bus.

`./dev demo` flies ``missions/demo.toml`` with ``gcs run --sim --speedup 10``; the same
mission with ``[network] bus = "memory"`` is the comparison. The two are flown in turn,
``--runs`` times each, and the wall time, working time and targets found of every run
are reported, with the ratio of the mean wall times.

    python -m benchmarks.demo_bus [--mission missions/demo.toml] [--runs 2]
        [--speedup 10] [--out F.md]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.full_stack import fly
from benchmarks.machine import command_line, emit, header

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "missions" / "demo.toml"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=Path, default=DEMO)
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    walls: dict[str, list[float]] = {"zenoh": [], "memory": []}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        text = args.mission.read_text()
        if "[network]" in text or "[[vehicles]]" not in text:
            raise SystemExit(f"{args.mission}: expected a mission with [[vehicles]] and no "
                             "[network] table")
        memory = Path(tmp) / "memory.toml"
        memory.write_text(text.replace("[[vehicles]]", '[network]\nbus = "memory"\n\n'
                                       "[[vehicles]]", 1))
        for k in range(args.runs):
            for bus, mission in (("zenoh", args.mission), ("memory", memory)):
                r = fly(mission, args.speedup, Path(tmp) / f"{bus}{k}")
                walls[bus].append(r["run"]["wall_s"])
                worst = max(v["setpoints"]["max_s"] for v in r["vehicle_runs"])
                rows.append(f"| {bus} | {k + 1} | {r['run']['wall_s']:.1f} | "
                            f"{r['working_time_s']:.1f} | {r['targets_found']}/"
                            f"{r['targets_total']} | {1e3 * worst:.0f} |")
                print(rows[-1], flush=True)
    ratio = float(np.mean(walls["zenoh"]) / np.mean(walls["memory"]))
    text = "\n".join([
        "# The demo on the Zenoh bus against the in-memory bus", "",
        header(command_line("benchmarks.demo_bus", argv).strip()), "",
        f"`{args.mission.name}`, `gcs run --sim --speedup {args.speedup:g}`, the two buses "
        f"flown in turn, {args.runs} run(s) each. Worst interval: the longest between two "
        "setpoints of any vehicle, ms of mission time.", "",
        "| bus | run | wall s | working time s | found | worst interval ms |",
        "|---|---|---|---|---|---|", *rows, "",
        f"Mean wall time, Zenoh / memory: **{ratio:.3f}**.", ""])
    emit(text, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
