"""``gcs run`` and ``gcs agent``: argument checks, the runner, the report, the summary."""

from __future__ import annotations

import argparse
import asyncio
import sys
from dataclasses import replace
from pathlib import Path

from gcs.mission import MissionFileError, load_mission, load_mission_scene


class RunUsageError(Exception):
    """A bad flag for ``gcs run``; the text names it."""


def _check(args: argparse.Namespace) -> None:
    if args.speedup is None:
        args.speedup = 1.0
    if not 0 < args.speedup <= 100:
        raise RunUsageError(f"--speedup: expected a number in (0, 100], got {args.speedup:g}")
    if getattr(args, "relaunch", False) and args.resume is None:
        raise RunUsageError("--relaunch: only with --resume DIR (for a new mission, set "
                            "run.relaunch_after_failsafe in the mission file)")


def _fly(mission, scene, args, out: Path, fleet_mission=None, resume=None) -> int:
    from gcs.live import LiveStatus
    from gcs.report import write_report
    from gcs.run import MissionRunner

    if args.sim:
        for k, v in enumerate(mission.vehicles):
            if v.connection is not None and not v.connection.startswith(("udpin:", "udp:",
                                                                         "udpout:")):
                raise MissionFileError(mission.path, f"vehicles[{k}].connection",
                                       "--sim needs a UDP connection (udpin: or udpout:)")
    runner = MissionRunner(mission, scene, out_dir=out, sim=args.sim, speedup=args.speedup,
                           progress=LiveStatus(), fleet_mission=fleet_mission, resume=resume,
                           relaunch=getattr(args, "relaunch", False))
    result = asyncio.run(runner.run())
    summary = write_report(result)
    print(summary)
    print(f"report: {out / 'report.md'} (and report.json, map.png, *.geojson, *.tlog)")
    failed = [a for a in result.agents if a.record.error]
    return 130 if result.aborted else (1 if failed and len(failed) == len(result.agents) else 0)


def run_command(args: argparse.Namespace) -> int:
    if args.resume is not None:
        return resume_command(args)
    if args.mission is None:
        raise RunUsageError("expected a MISSION file, or --resume DIR")
    _check(args)
    mission = load_mission(args.mission)
    scene = load_mission_scene(mission)
    out = args.out or Path("out") / mission.name
    return _fly(mission, scene, args, out)


def agent_command(args: argparse.Namespace) -> int:
    if args.resume is not None:
        for flag, value in (("--mission", args.mission), ("--vehicle", args.vehicle)):
            if value is not None:
                raise RunUsageError(f"--resume: takes no {flag} (the journal names it), got "
                                    f"{value}")
        return resume_command(args)
    if args.mission is None or args.vehicle is None:
        missing = "--mission" if args.mission is None else "--vehicle"
        raise RunUsageError(f"{missing}: required (or --resume DIR)")
    _check(args)
    mission = load_mission(args.mission)
    chosen = [v for v in mission.vehicles if v.id == args.vehicle]
    if not chosen:
        ids = ", ".join(str(v.id) for v in mission.vehicles)
        raise RunUsageError(f"--vehicle: expected one of the mission's ids ({ids}), "
                            f"got {args.vehicle}")
    whole, mission = mission, replace(mission, vehicles=tuple(chosen))
    scene = load_mission_scene(mission)
    out = args.out or Path("out") / f"{mission.name}-{args.vehicle}"
    return _fly(mission, scene, args, out, fleet_mission=whole)


def resume_command(args: argparse.Namespace) -> int:
    """``gcs run --resume DIR``: the mission, --sim and --speedup come from the journal;
    flags that disagree with it are refused."""
    from gcs.resume import load_resume, sim_alive

    if args.mission is not None:
        raise RunUsageError(f"--resume: takes no MISSION (the journal names it), got "
                            f"{args.mission}")
    if args.out is not None and args.out.resolve() != args.resume.resolve():
        raise RunUsageError("--out: a resumed mission writes into its --resume folder")
    plan = load_resume(args.resume,
                       warn=lambda text: print(f"gcs: warning: {text}", file=sys.stderr))
    if args.sim and not plan.sim:
        raise RunUsageError("--sim: the journal's mission flew real vehicles, not vehicle-sim")
    if args.speedup is not None and args.speedup != plan.speedup:
        raise RunUsageError(f"--speedup: the journal's mission runs at {plan.speedup:g}, "
                            f"got {args.speedup:g}")
    if plan.sim:
        alive = {vid for vid, pid in plan.sim_pids.items() if sim_alive(pid, vid)}
        if not alive:
            pids = ", ".join(str(p) for p in plan.sim_pids.values())
            raise RunUsageError(f"--resume: no vehicle-sim of the mission is running (pids "
                                f"{pids}): nothing to fly")
        for vid in sorted(set(plan.sim_pids) - alive):
            print(f"gcs: warning: vehicle {vid}: its vehicle-sim (pid {plan.sim_pids[vid]}) "
                  "is not running", file=sys.stderr)
    args.sim, args.speedup = plan.sim, plan.speedup
    return _fly(plan.mission, plan.scene, args, plan.out_dir,
                fleet_mission=plan.fleet_mission, resume=plan)
