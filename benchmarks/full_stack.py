"""The full stack at speed-up: `gcs run --sim` against vehicle-sim processes, with the
setpoint stream measured in simulated time from the tlogs.

Run: ``.venv/bin/python -m benchmarks.full_stack [--mission missions/demo.toml]
[--speedups 10,20] [--out F]``

For each speed-up the mission is flown once (real processes, real UDP on 127.0.0.1).
From each vehicle's tlog (stamped on the mission clock): the SET_POSITION_TARGET_LOCAL_NED
sent during the search, their mean rate, the p50/p99/max interval between them in
simulated time, the share of intervals later than 1.5 periods (a missed deadline), and
the seconds of the search holding fewer setpoints than the mission's rate (a rate
deficit). Also the run's working time against `gcs simulate` of the same mission.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from pymavlink import mavutil

from benchmarks.machine import command_line, emit, header
from gcs.mission import load_mission, load_mission_scene
from gcs.sim import fleet_for, simulate

ROOT = Path(__file__).resolve().parents[1]


def setpoint_times(tlog: Path) -> np.ndarray:
    m = mavutil.mavlink_connection(str(tlog))
    t = []
    while m.recv_match(type="SET_POSITION_TARGET_LOCAL_NED") is not None:
        t.append(m.timestamp)
    m.close()
    return np.asarray(t)


#: the flight mode the ground flies the search in: PX4 OFFBOARD (main mode 6 of
#: custom_mode bits 16-23), ArduCopter GUIDED (4)
SEARCH_MODE = {"px4": lambda cm: (cm >> 16) & 0xFF == 6, "ardupilot": lambda cm: cm == 4}


def failsafe_t(tlog: Path, t0: float, t_end: float, autopilot: str = "px4") -> float | None:
    """When the vehicle left the search mode on its own during the search (tlog time of
    its first HEARTBEAT in another mode between ``t0`` and ``t_end``; None: it never did).
    The ground ends the search before it commands the return, so any such change in
    that window is the vehicle's failsafe."""
    in_search = SEARCH_MODE["px4" if autopilot == "mavsdk" else autopilot]
    m = mavutil.mavlink_connection(str(tlog))
    try:
        while (msg := m.recv_match(type="HEARTBEAT")) is not None:
            if msg.get_srcComponent() != 1 or msg.type == 6:  # the autopilot's own only
                continue
            if t0 <= m.timestamp <= t_end and not in_search(msg.custom_mode):
                return m.timestamp
    finally:
        m.close()
    return None


def stream_stats(t: np.ndarray, hz: float) -> dict:
    d = np.diff(t)
    edges = np.arange(t[0], t[-1] - 1.0, 1.0)
    counts = np.searchsorted(t, edges + 1.0) - np.searchsorted(t, edges)
    return {"n": len(t), "rate_hz": len(t) / (t[-1] - t[0]),
            "p50_ms": float(np.percentile(d, 50) * 1e3),
            "p99_ms": float(np.percentile(d, 99) * 1e3), "max_ms": float(d.max() * 1e3),
            "late_share": float((d > 1.5 / hz).mean()),
            "deficit_s": int((counts < hz - 1e-9).sum()), "seconds": len(counts)}


def fly(mission: Path, speedup: float, out: Path) -> dict:
    proc = subprocess.run([sys.executable, "-m", "gcs.cli", "run", str(mission), "--sim",
                           "--speedup", str(speedup), "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"gcs run failed ({proc.returncode}): {proc.stderr[-500:]}")
    return json.loads((out / "report.json").read_text())


def plot(intervals: dict[float, np.ndarray], hz: float, path: Path) -> None:
    """Setpoint intervals (simulated ms, all vehicles) per speed-up, with the late line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 3.8))
    top = max(float(d.max()) for d in intervals.values()) * 1e3
    bins = np.linspace(0.0, max(top, 3e3 / hz), 80)
    for k, d in sorted(intervals.items()):
        late = float((d > 1.5 / hz).mean())
        ax.hist(d * 1e3, bins=bins, histtype="step", lw=1.6,
                label=f"speed-up {k:g}: {100 * late:.2f}% late")
    ax.axvline(1.5e3 / hz, color="crimson", lw=0.9, ls="--")
    ax.text(1.5e3 / hz, 1.0, " late", color="crimson", fontsize=8, va="bottom")
    ax.set_yscale("log")
    ax.set_xlabel("interval between setpoints (ms of mission time)")
    ax.set_ylabel("intervals")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=Path, default=ROOT / "missions" / "demo.toml")
    ap.add_argument("--speedups", default="10,20")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--plot", type=Path, help="write the interval histograms here (PNG)")
    args = ap.parse_args(argv)
    m = load_mission(args.mission)
    scene = load_mission_scene(m)
    ideal = simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                     settings=m.search, vehicles=fleet_for(m, scene, None),
                     time_budget_s=m.time_budget_s, dt_s=m.sim.dt_s, seed=m.sim.seed).metrics
    hz = m.run.setpoint_hz
    rows, summary, intervals = [], [], {}
    for k in [float(s) for s in args.speedups.split(",")]:
        with tempfile.TemporaryDirectory() as tmp:
            r = fly(args.mission, k, Path(tmp))
            t0 = r["run"]["search_start_tlog_s"]
            for v in r["vehicle_runs"]:
                t = setpoint_times(Path(tmp) / f"vehicle{v['id']}.tlog")
                t = t[(t >= t0) & (t <= t0 + v["search_end_t_s"])]
                s = stream_stats(t, hz)
                intervals[k] = np.concatenate([intervals.get(k, np.zeros(0)), np.diff(t)])
                rows.append(f"| {k:g} | {v['id']} | {s['n']} | {s['rate_hz']:.2f} | "
                            f"{s['p50_ms']:.0f} | {s['p99_ms']:.0f} | {s['max_ms']:.0f} | "
                            f"{100 * s['late_share']:.2f}% | {s['deficit_s']}/{s['seconds']} |")
                print(rows[-1], flush=True)
        gap = r["working_time_s"] / ideal["working_time_s"] - 1.0
        summary.append(f"| {k:g} | {r['run']['wall_s']:.0f} | {r['targets_found']}/"
                       f"{r['targets_total']} | {r['working_time_s']:.1f} | "
                       f"{ideal['working_time_s']:.1f} | {100 * gap:+.1f}% |")
        print(summary[-1], flush=True)
    cmd = command_line("benchmarks.full_stack", argv)
    text = "\n".join([
        "# Full stack at speed-up: setpoint stream in simulated time", "",
        header(cmd.strip()), "",
        f"Mission `{args.mission.name}`, {len(m.vehicles)} vehicles, setpoints at {hz:g} Hz "
        "of mission time. Interval statistics are in simulated milliseconds; late = an "
        f"interval over 1.5 periods ({1.5e3 / hz:.0f} ms); deficit = seconds of the search "
        f"with fewer than {hz:g} setpoints.", "",
        "| speed-up | vehicle | setpoints | rate Hz | p50 ms | p99 ms | max ms | late "
        "| deficit s |", "|---|---|---|---|---|---|---|---|---|", *rows, "",
        "| speed-up | wall s | found | working time s | gcs simulate s | gap |",
        "|---|---|---|---|---|---|", *summary, ""])
    emit(text, args.out)
    if args.plot is not None:
        plot(intervals, hz, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
