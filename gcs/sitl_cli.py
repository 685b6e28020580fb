"""``gcs sitl MISSION``: real autopilot firmware (SITL) for every vehicle of a mission.

One instance per vehicle, at its start point, with its id as MAVLink system id; prints
each vehicle's ``connection = "..."`` line and companion port, then runs until Ctrl-C
(SIGINT or SIGTERM: every instance stopped, exit 0). ``--print-mission PATH`` writes a
copy of the mission with those connections (and the autopilot) filled in, for
``gcs run PATH``. Bad flags are one line on stderr and exit 2; missing binaries, a busy
port or an instance that dies are one line and exit 1.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

from gcs.sitl import (
    AUTOPILOTS,
    MAX_SPEEDUP,
    SitlError,
    SitlFleet,
    default_autopilot,
)

EXIT_USAGE = 2
EXIT_FAILED = 1
#: mission keys holding a path relative to the mission file's folder
_PATH_KEYS = (("scene", "file"), ("scene", "dem"), ("run", "signing_key_file"),
              ("zenoh", "config_file"))


class SitlUsageError(Exception):
    """A bad flag for ``gcs sitl``; the text names it."""


def add_parser(subparsers: Any) -> None:
    """Add ``sitl`` to an argparse subparsers object."""
    s = subparsers.add_parser("sitl", help="run ArduCopter or PX4 SITL for a mission's vehicles")
    s.add_argument("mission", type=Path, help="mission file (TOML)")
    s.add_argument("--autopilot", help="ardupilot or px4 (default: ardupilot if every vehicle "
                                       "says autopilot = \"ardupilot\", else px4)")
    s.add_argument("--speedup", default="1", help="simulated seconds per wall second (default 1)")
    s.add_argument("--out", type=Path, help="folder for the instances' working folders and logs "
                                            "(default out/sitl-<mission>-<time>)")
    s.add_argument("--udp", action="store_true",
                   help="ArduCopter: SERIAL0 sends UDP to the ground (udpin:) instead of TCP")
    s.add_argument("--instance", default="0",
                   help="first SITL instance number; ports move with it (default 0)")
    s.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="an autopilot parameter for every instance (repeatable)")
    s.add_argument("--print-mission", type=Path, metavar="PATH",
                   help="write a copy of the mission with the connections filled in")
    s.add_argument("--dry-run", action="store_true",
                   help="print the connections (and write --print-mission) without starting")
    s.set_defaults(func=sitl_command)


def _number(flag: str, text: str, ok, expected: str, kind=float) -> Any:
    try:
        value = kind(text)
    except ValueError:
        raise SitlUsageError(f"{flag}: expected {expected}, got {text!r}") from None
    if not ok(value):
        raise SitlUsageError(f"{flag}: expected {expected}, got {text!r}")
    return value


def _parse_params(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for text in items:
        name, sep, raw = text.partition("=")
        name = name.strip()
        if not sep or not re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", name):
            raise SitlUsageError(f"--param: expected NAME=VALUE with a parameter name of up to "
                                 f"16 capitals, digits and _, got {text!r}")
        out[name] = _number("--param", raw.strip(), math.isfinite, f"a number for {name}")
    return out


def check_args(args: argparse.Namespace, mission: Any) -> dict[str, Any]:
    """The fleet's settings from the flags, or :class:`SitlUsageError`."""
    autopilot = args.autopilot or default_autopilot(mission)
    if autopilot not in AUTOPILOTS:
        raise SitlUsageError(f"--autopilot: expected one of {', '.join(AUTOPILOTS)}, "
                             f"got {autopilot!r}")
    speedup = _number("--speedup", args.speedup, lambda v: 0 < v <= MAX_SPEEDUP,
                      f"a number in (0, {MAX_SPEEDUP:g}]")
    first = _number("--instance", args.instance, lambda v: v >= 0, "a non-negative integer",
                    int)
    top = 9 if autopilot == "px4" else 99
    if first + len(mission.vehicles) - 1 > top:
        raise SitlUsageError(f"--instance: {len(mission.vehicles)} {autopilot} instance(s) from "
                             f"{first} would pass {top}, the last instance with its own ports")
    if args.udp and autopilot != "ardupilot":
        raise SitlUsageError("--udp: only with --autopilot ardupilot (PX4 always speaks UDP)")
    out = args.out or Path("out") / f"sitl-{mission.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    pm = args.print_mission
    if pm is not None and pm.resolve() == Path(mission.path).resolve():
        raise SitlUsageError("--print-mission: expected a new file, not the mission itself")
    return dict(autopilot=autopilot, speedup=speedup, first_instance=first, udp=args.udp,
                base_dir=out, params=_parse_params(args.param))


# ---------------------------------------------------------------- the mission's copy


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else
                                                 ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v)  # JSON string escapes are valid TOML basic-string escapes
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _array_of_tables(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def dump_toml(data: dict[str, Any]) -> str:
    """TOML for a ``tomllib``-shaped dict: top-level tables as ``[name]``, arrays of
    tables as ``[[name]]``, anything deeper inline (enough for mission files)."""
    lines = [f"{_key(k)} = {_value(v)}" for k, v in data.items()
             if not isinstance(v, dict) and not _array_of_tables(v)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{_key(k)}]"] + [f"{_key(a)} = {_value(b)}" for a, b in v.items()]
        elif _array_of_tables(v):
            for item in v:
                lines += ["", f"[[{_key(k)}]]"] + [f"{_key(a)} = {_value(b)}"
                                                   for a, b in item.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


def mission_copy(src: Path, dest: Path, connections: dict[int, str], autopilot: str) -> str:
    """The text of ``src`` with every vehicle's ``connection`` (and ``autopilot``) set,
    its relative paths rewritten relative to ``dest``'s folder."""
    data = tomllib.loads(src.read_text(encoding="utf-8"))
    here, there = src.resolve().parent, dest.resolve().parent

    def moved(p: Any) -> Any:
        if not isinstance(p, str) or Path(p).is_absolute():
            return p
        return os.path.relpath(here / p, there)

    for table, key in _PATH_KEYS:
        t = data.get(table)
        if isinstance(t, dict) and key in t:
            t[key] = moved(t[key])
    for v in data.get("vehicles", []):
        if "signing_key_file" in v:
            v["signing_key_file"] = moved(v["signing_key_file"])
        v["connection"] = connections[v["id"]]
        if autopilot == "ardupilot":
            v["autopilot"] = "ardupilot"
        elif v.get("autopilot") != "mavsdk":  # mavsdk flies PX4 too
            v["autopilot"] = "px4"
    head = (f"# Written by `gcs sitl` from {src}: every vehicle's connection points at the\n"
            f"# {autopilot} SITL instance started for it (comments of the original dropped).\n\n")
    return head + dump_toml(data)


# ---------------------------------------------------------------- the command


def _report(fleet: SitlFleet, mission: Any) -> list[str]:
    lines = []
    for inst, v in zip(fleet.instances, mission.vehicles, strict=True):
        h = inst.home
        lines += [f"vehicle {v.id}: {fleet.autopilot} SITL instance {inst.instance}, sysid "
                  f"{inst.sysid}, home {h.lat_deg:.7f}, {h.lon_deg:.7f}, {h.alt_m:.1f} m "
                  f"(start {v.start_xy_m[0]:g}, {v.start_xy_m[1]:g})",
                  f'  connection = "{inst.ground}"',
                  f"  companion: {inst.companion}",
                  f"  log: {inst.log_path}"]
    return lines


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def sitl_command(args: argparse.Namespace) -> int:
    from gcs.mission import load_mission  # MissionFileError reaches gcs.cli: exit 2

    mission = load_mission(args.mission)
    try:
        settings = check_args(args, mission)
        fleet = SitlFleet.for_mission(mission, **settings)
    except (SitlUsageError, SitlError) as exc:  # a bad flag or --param
        print(f"gcs: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    connections = {v.id: inst.ground for v, inst in zip(mission.vehicles, fleet, strict=True)}
    if args.dry_run:
        print("\n".join(_report(fleet, mission)), flush=True)
        _write_copy(args, mission, connections, fleet)
        return 0
    # SIGINT too: a shell starts background jobs with SIGINT ignored
    old = {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        try:
            fleet.start()
        except SitlError as exc:
            print(f"gcs: error: {exc}", file=sys.stderr)
            return EXIT_FAILED
        print("\n".join(_report(fleet, mission)), flush=True)
        _write_copy(args, mission, connections, fleet)
        print(f"{fleet.count} {fleet.autopilot} SITL instance(s) running at speedup "
              f"{fleet.speedup:g} (logs in {fleet.base_dir}); Ctrl-C stops them", flush=True)
        while True:
            time.sleep(0.5)
            dead = fleet.exited()
            if dead:
                i = dead[0]
                print(f"gcs: error: {fleet.autopilot} instance {i.instance} exited (code "
                      f"{i.process.returncode}): {i.last_log_line()} (log {i.log_path})",
                      file=sys.stderr)
                return EXIT_FAILED
    except KeyboardInterrupt:
        print("gcs sitl: stopping", file=sys.stderr, flush=True)
        return 0
    finally:
        fleet.stop()
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _write_copy(args: argparse.Namespace, mission: Any, connections: dict[int, str],
                fleet: SitlFleet) -> None:
    if args.print_mission is None:
        return
    dest = args.print_mission
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text(mission_copy(Path(mission.path), dest, connections, fleet.autopilot),
                    encoding="utf-8")
    print(f"wrote {dest}: fly it with gcs run {dest} --speedup {fleet.speedup:g}", flush=True)
