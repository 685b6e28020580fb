"""The ``gcs`` command line.

Operator-facing errors (bad mission or scene files, bad flags) are one line on
stderr and exit code 2; a peer bus that cannot open (no router, credentials refused)
or a vehicle that did not take a signing key (``gcs signing provision``) is one line
and exit code 1. No traceback reaches an operator.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from gcs import signing_cli, sitl_cli
from gcs.clock import perf_timer
from gcs.journal import JournalError
from gcs.memory import tune_allocator
from gcs.metrics import write_json
from gcs.mission import (
    GeneratorParamError,
    MissionFileError,
    SceneFileError,
    load_mission,
    load_mission_scene,
    scene_cli,
)
from gcs.monitor_cli import MonitorUsageError
from gcs.peers import PeerBusError
from gcs.planner.registry import planner_names
from gcs.progress import ProgressBar
from gcs.run_cli import RunUsageError
from gcs.sim import fleet_for, simulate

EXIT_USAGE = 2


class UsageError(Exception):
    """A bad command-line value; the message names the flag."""


def main(argv: Sequence[str] | None = None) -> int:
    tune_allocator()  # map-sized arrays back to the system when freed (gcs.memory)
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (MissionFileError, SceneFileError, GeneratorParamError, UsageError,
            RunUsageError, MonitorUsageError, JournalError,
            signing_cli.SigningUsageError) as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (PeerBusError, signing_cli.SigningFailed) as exc:  # not bad input: the network
        # or the vehicle refused (exit 1)
        print(f"gcs: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("gcs: interrupted", file=sys.stderr)
        return 130


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gcs", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("simulate", help="fly a mission in fast simulated time")
    s.add_argument("mission", type=Path, help="mission file (TOML)")
    s.add_argument("--planner", help=f"override [search].planner ({', '.join(planner_names())})")
    s.add_argument("--vehicles", type=int, help="fly this many vehicles (see docs/flying.md)")
    s.add_argument("--seed", type=int, help="override [sim].seed")
    s.add_argument("--json", type=Path, help="write the metrics JSON here")
    s.add_argument("--no-timing", action="store_true",
                   help="do not measure planner step time (planner_step_ms is null)")
    s.add_argument("--quiet", action="store_true", help="print no summary")
    s.set_defaults(func=cmd_simulate)
    b = sub.add_parser("bench", help="run a benchmark suite of simulated missions")
    b.add_argument("--suite", default="paper", choices=["paper"], help="which suite")
    b.add_argument("--seeds", type=int, default=3,
                   help="scene seeds per scene (default 3: fits 30 min on 2 cores)")
    b.add_argument("--quick", action="store_true", help="one seed, fewer fleet sizes (CI)")
    b.add_argument("--out", type=Path, required=True, help="output folder")
    b.add_argument("--jobs", type=int, help="worker processes (default: one per core)")
    b.add_argument("--scenes", nargs="+", help="mission files to use instead of the paper's")
    b.add_argument("--report-only", action="store_true",
                   help="rebuild results.md and the figures from OUT/runs without flying")
    b.set_defaults(func=cmd_bench)
    r = sub.add_parser("run", help="fly a mission over MAVLink (one agent per vehicle)")
    r.add_argument("mission", type=Path, nargs="?", help="mission file (TOML)")
    r.add_argument("--sim", action="store_true", help="start one vehicle-sim per vehicle")
    r.add_argument("--speedup", type=float, default=None,
                   help="the vehicles' seconds per wall second (default 1): vehicle-sim's "
                        "with --sim, else the speed-up the SITL vehicles were started with")
    r.add_argument("--out", type=Path, help="report folder (default out/<mission name>)")
    r.add_argument("--resume", type=Path, metavar="DIR",
                   help="restart a killed mission from DIR/journal.jsonl (no MISSION; --sim "
                        "and --speedup come from the journal)")
    r.add_argument("--relaunch", action="store_true",
                   help="with --resume: take off again vehicles found landed (the mission's "
                        "run.relaunch_after_failsafe otherwise decides)")
    r.set_defaults(func=cmd_run)
    g = sub.add_parser("agent", help="fly one vehicle of a mission (no peers)")
    g.add_argument("--mission", type=Path, help="mission file (TOML)")
    g.add_argument("--vehicle", type=int, help="the vehicle's id")
    g.add_argument("--sim", action="store_true", help="start a vehicle-sim for it")
    g.add_argument("--speedup", type=float, default=None,
                   help="the vehicle's seconds per wall second (default 1)")
    g.add_argument("--out", type=Path, help="report folder (default out/<mission>-<id>)")
    g.add_argument("--resume", type=Path, metavar="DIR",
                   help="restart a killed agent from DIR/journal.jsonl (no --mission or "
                        "--vehicle: the journal names them)")
    g.add_argument("--relaunch", action="store_true",
                   help="with --resume: take off again a vehicle found landed")
    g.set_defaults(func=cmd_agent)
    m = sub.add_parser("monitor", help="follow a running mission over Zenoh (listen only)")
    m.add_argument("mission", type=Path, help="mission file (TOML)")
    m.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="a Zenoh endpoint to connect to (repeatable; default: from [zenoh])")
    m.add_argument("--mode", choices=["client", "peer"], help="Zenoh mode (default client)")
    m.add_argument("--duration", type=float, help="stop after this many seconds")
    m.set_defaults(func=cmd_monitor)
    scene_cli.add_parser(sub)
    signing_cli.add_parser(sub)
    sitl_cli.add_parser(sub)
    return p


def cmd_monitor(args: argparse.Namespace) -> int:
    from gcs.monitor_cli import monitor_command

    return monitor_command(args)


def cmd_run(args: argparse.Namespace) -> int:
    from gcs.run_cli import run_command

    return run_command(args)


def cmd_agent(args: argparse.Namespace) -> int:
    from gcs.run_cli import agent_command

    return agent_command(args)


def cmd_simulate(args: argparse.Namespace) -> int:
    mission = load_mission(args.mission)
    settings = mission.search
    if args.planner:
        if args.planner not in planner_names():
            raise UsageError(
                f"--planner: expected one of {', '.join(planner_names())}, got {args.planner!r}"
            )
        settings = replace(settings, planner=args.planner)
    if settings.planner not in planner_names():
        raise UsageError(f"{mission.path}: search.planner: planner {settings.planner!r} is not "
                         f"available; expected one of {', '.join(planner_names())}")
    scene = load_mission_scene(replace(mission, search=settings))
    try:
        vehicles = fleet_for(mission, scene, args.vehicles)
    except ValueError as exc:
        raise UsageError(f"--vehicles: {exc}") from None
    seed = mission.sim.seed if args.seed is None else args.seed
    bar = ProgressBar(f"{mission.name}/{settings.planner}")
    result = simulate(
        grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
        settings=settings, vehicles=vehicles, time_budget_s=mission.time_budget_s,
        dt_s=mission.sim.dt_s, seed=seed, mission_name=mission.name,
        timer=None if args.no_timing else perf_timer, progress=bar, network=mission.network,
    )
    bar.close()
    if args.json:
        write_json(result.metrics, args.json)
    if not args.quiet:
        print(summary(result.metrics))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from gcs.bench.run import bench_paper

    if args.seeds < 1:
        raise UsageError(f"--seeds: expected a positive integer, got {args.seeds}")
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs: expected a positive integer, got {args.jobs}")
    for s in args.scenes or []:
        load_mission(s)  # a bad mission fails here, before any run starts
    command = "gcs " + " ".join(sys.argv[1:]) if sys.argv[1:] else "gcs bench"
    try:
        return bench_paper(seeds=args.seeds, quick=args.quick, out=args.out, jobs=args.jobs,
                           scenes=args.scenes, command=command, report_only=args.report_only)
    except FileNotFoundError as exc:
        raise UsageError(f"--report-only: {exc}") from None


def summary(m: dict) -> str:
    """A short human summary of one run's metrics."""
    lines = [
        f"mission {m['mission']} | planner {m['planner']} | seed {m['seed']} | "
        f"{len(m['vehicles'])} vehicle(s)",
        f"found {m['targets_found']}/{m['targets_total']} targets; "
        f"working time {m['working_time_s']:.1f} s",
        "  vehicle   path (m)   finish (s)",
    ]
    for v in m["vehicles"]:
        lines.append(f"  {v['id']:>7}   {v['path_length_m']:8.1f}   {v['finish_time_s']:9.1f}")
    lines.append(f"total path {m['total_path_length_m']:.1f} m")
    st = m["planner_step_ms"]
    if st:
        lines.append(f"planner step p50 {st['p50']:.2f} ms, p99 {st['p99']:.2f} ms, "
                     f"max {st['max']:.2f} ms")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
