"""The ``vehicle-sim`` command line.

    vehicle-sim --sysid N --connect CONN [--profile px4|ardupilot] [--scene scene.npz]
                [--home LAT,LON,ALT] [--speedup K] [--count N] [--shared-port]
                [--companion CONN] [--signing-key-file PATH] ...
    vehicle-sim detector --scene SCENE.npz --connect CONN ...   (``vehicle_sim.detector``)

Errors are one line naming the flag and what was expected, with exit code 2.
SIGINT and SIGTERM stop the simulator cleanly (exit code 0).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from vehicle_sim.clock import ScaledClock, unix_time_s
from vehicle_sim.geo import DEFAULT_ORIGIN, GeoOrigin
from vehicle_sim.profiles import PROFILES
from vehicle_sim.runner import Running, SimConfig, run
from vehicle_sim.scene import SceneError, SceneTruth, load_scene
from vehicle_sim.signing import SigningKey, SigningKeyError, TimestampStore, load_key
from vehicle_sim.transport import parse_conn
from vehicle_sim.vehicle import VehicleConfig, default_start


class CliError(Exception):
    def __init__(self, flag: str, message: str) -> None:
        super().__init__(f"{flag}: {message}")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit code 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="vehicle-sim",
                description="a software multicopter speaking MAVLink 2 over UDP")
    a = p.add_argument
    a("--sysid", type=str, default="1", help="MAVLink system id 1..250 (first of --count)")
    a("--connect", type=str, default="udpin:127.0.0.1:14540",
      help="udpin:HOST:PORT or udpout:HOST:PORT; with --count the port grows by one per vehicle")
    a("--profile", type=str, default="px4", help="px4 or ardupilot")
    a("--scene", type=str, default=None, help="scene .npz: targets for the camera, fence, starts")
    a("--home", type=str, default=None, help="LAT,LON,ALT of the scene origin (WGS84, m AMSL)")
    a("--start", type=str, default=None, help="X,Y start in the scene frame, metres (one vehicle)")
    a("--speedup", type=str, default="1", help="simulated seconds per wall second (> 0)")
    a("--count", type=str, default="1", help="number of vehicles in this process")
    a("--shared-port", action="store_true", help="all vehicles on the one --connect port")
    a("--seed", type=str, default="0", help="seed for GPS noise and wind")
    a("--gps-noise", type=str, default="0", help="GPS position error sd, metres (0: off)")
    a("--wind", type=str, default=None, help="NORTH,EAST mean wind, m/s")
    a("--gust", type=str, default="0", help="wind gust sd, m/s")
    a("--fov", type=str, default="90", help="camera field of view, degrees (0, 180)")
    a("--param", action="append", default=[], metavar="NAME=VALUE",
      help="initial parameter value (repeatable)")
    a("--signing-key-file", type=str, default=None, metavar="PATH",
      help="MAVLink 2 signing key (64 hex characters): sign everything, accept only signed "
           "commands; timestamps are kept in PATH.timestamp")
    a("--signing-store", type=str, default=None, metavar="DIR",
      help="ArduPilot profile: where a key sent with SETUP_SIGNING is kept "
           "(sysid-N.key; default: a fresh temporary directory)")
    a("--companion", type=str, default=None, metavar="CONN",
      help="a second link per vehicle (udpin/udpout, the port grows like --connect's) for "
           "a companion computer; the vehicle forwards between its links as the firmware does")
    a("--origin-offset", type=str, default="0,0,0", metavar="N,E,D",
      help="the EKF origin relative to the start point (home), NED metres: local positions "
           "are relative to it (D < 0: the origin is above home)")
    a("--mavlink-mode", type=str, default="normal",
      help="px4: the ground link's stream set, normal or onboard")
    a("--no-camera", action="store_true", help="no simulated camera even with --scene")
    a("--photo-interval", type=str, default=None, metavar="S",
      help="the camera takes a photo every S simulated seconds in the air "
           "(CAMERA_IMAGE_CAPTURED); default off")
    a("--link-outage", action="append", default=[], metavar="START:DURATION",
      help="fault injection: the radio link is dead (nothing sent, nothing received) for "
           "DURATION seconds from START seconds of simulated time (repeatable)")
    a("--verbose", "-v", action="store_true", help="log debug messages")
    a("--version", action="store_true", help="print the version and exit")
    return p


def _int(flag: str, text: str, lo: int, hi: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise CliError(flag, f"expected an integer {lo}..{hi}, got {text!r}") from None
    if not lo <= v <= hi:
        raise CliError(flag, f"expected an integer {lo}..{hi}, got {v}")
    return v


def _float(flag: str, text: str, *, lo: float | None = None, hi: float | None = None,
           strict_lo: bool = False, what: str = "a number") -> float:
    try:
        v = float(text)
    except ValueError:
        raise CliError(flag, f"expected {what}, got {text!r}") from None
    bad = v != v or v in (float("inf"), float("-inf"))
    if lo is not None:
        bad = bad or (v <= lo if strict_lo else v < lo)
    if hi is not None:
        bad = bad or v > hi
    if bad:
        raise CliError(flag, f"expected {what}, got {text!r}")
    return v


def _floats(flag: str, text: str, n: int, what: str) -> list[float]:
    parts = text.split(",")
    if len(parts) != n:
        raise CliError(flag, f"expected {what}, got {text!r}")
    return [_float(flag, t, what=what) for t in parts]


def _home(text: str | None) -> GeoOrigin:
    if text is None:
        return DEFAULT_ORIGIN
    lat, lon, alt = _floats("--home", text, 3, "LAT,LON,ALT in degrees and metres")
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and -500 <= alt <= 10000):
        raise CliError("--home", f"expected latitude -90..90, longitude -180..180, "
                                 f"altitude -500..10000 m, got {text!r}")
    return GeoOrigin(lat_deg=lat, lon_deg=lon, alt_m=alt)


def _params(items: list[str], profile: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise CliError("--param", f"expected NAME=VALUE, got {item!r}")
        out[name] = _float("--param", value, what=f"a number for {name}")
    return out


def config_from_args(args: argparse.Namespace) -> tuple[SimConfig, float]:
    profile = args.profile
    if profile not in PROFILES:
        raise CliError("--profile", f"expected one of {', '.join(PROFILES)}, got {profile!r}")
    count = _int("--count", args.count, 1, 250)
    sysid = _int("--sysid", args.sysid, 1, 251 - count)
    speedup = _float("--speedup", args.speedup, lo=0.0, hi=1000.0, strict_lo=True,
                     what="a number > 0 and <= 1000")
    try:
        conn = parse_conn(args.connect)
    except ValueError as e:
        raise CliError("--connect", str(e)) from None
    if conn.port and conn.port + count - 1 > 65535 and not args.shared_port:
        raise CliError("--connect", f"ports {conn.port}..{conn.port + count - 1} exceed 65535")
    scene = _scene(args.scene)
    geo = _home(args.home)
    starts = _starts(args.start, scene, count)
    seed = _int("--seed", args.seed, 0, 2**31 - 1)
    noise = _float("--gps-noise", args.gps_noise, lo=0.0, hi=100.0, what="metres >= 0")
    wind = (0.0, 0.0) if args.wind is None else tuple(_floats("--wind", args.wind, 2,
                                                               "NORTH,EAST in m/s"))
    gust = _float("--gust", args.gust, lo=0.0, hi=50.0, what="m/s >= 0")
    fov = _float("--fov", args.fov, lo=0.0, hi=179.0, strict_lo=True, what="degrees in (0, 179]")
    params = _params(args.param, profile)
    origin = tuple(_floats("--origin-offset", args.origin_offset, 3, "N,E,D in metres"))
    if any(abs(v) > 10000 for v in origin):
        raise CliError("--origin-offset",
                       f"expected metres within 10 km, got {args.origin_offset!r}")
    mode = args.mavlink_mode
    if mode not in ("normal", "onboard"):
        raise CliError("--mavlink-mode", f"expected normal or onboard, got {mode!r}")
    if mode != "normal" and profile != "px4":
        raise CliError("--mavlink-mode", "only with --profile px4 (ArduPilot has stream rates)")
    photo = None if args.photo_interval is None else _float(
        "--photo-interval", args.photo_interval, lo=0.0, hi=3600.0, strict_lo=True,
        what="seconds > 0 and <= 3600")
    vehicles = []
    for k in range(count):
        vc = VehicleConfig(sysid=sysid + k, profile=profile, geo=geo, start_xy_m=starts[k],
                           seed=seed, gps_noise_m=noise, wind_ne_mps=wind, gust_sd_mps=gust,
                           fov_deg=fov, params=params, origin_offset_ned_m=origin,
                           mavlink_mode=mode, camera=not args.no_camera,
                           photo_interval_s=photo)
        vehicles.append(vc)
    _check_params(vehicles[0], scene)
    conns = [conn] if args.shared_port else [conn.with_port_offset(k) for k in range(count)]
    companions = []
    if args.companion is not None:
        try:
            comp = parse_conn(args.companion)
        except ValueError as e:
            raise CliError("--companion", str(e)) from None
        if comp.port and comp.port + count - 1 > 65535 and not args.shared_port:
            raise CliError("--companion", f"ports {comp.port}..{comp.port + count - 1} exceed "
                                          "65535")
        companions = [comp] if args.shared_port else [comp.with_port_offset(k)
                                                      for k in range(count)]
    signing = _signing(args.signing_key_file)
    outages = tuple(_outage(t) for t in args.link_outage)
    return SimConfig(vehicles=vehicles, conns=conns, scene=scene, signing=signing,
                     link_outages=outages, companions=companions,
                     signing_store=None if args.signing_store is None
                     else Path(args.signing_store)), speedup


def _outage(text: str) -> tuple[float, float]:
    what = "START:DURATION, seconds of simulated time (START >= 0, DURATION > 0)"
    parts = text.split(":")
    if len(parts) != 2:
        raise CliError("--link-outage", f"expected {what}, got {text!r}")
    start = _float("--link-outage", parts[0], lo=0.0, what=what)
    duration = _float("--link-outage", parts[1], lo=0.0, strict_lo=True, what=what)
    return start, duration


def _signing(path: str | None) -> tuple[SigningKey, TimestampStore] | None:
    """The key and its timestamp state; the error names the flag, never the key."""
    if path is None:
        return None
    try:
        key = load_key(Path(path))
        return key, TimestampStore.beside(Path(path), unix_now=unix_time_s)
    except SigningKeyError as e:
        raise CliError("--signing-key-file", str(e)) from None


def _check_params(vc: VehicleConfig, scene: SceneTruth | None) -> None:
    from vehicle_sim.vehicle import SimVehicle

    try:
        SimVehicle(vc, scene)
    except ValueError as e:
        raise CliError("--param", str(e)) from None


def _scene(path: str | None) -> SceneTruth | None:
    if path is None:
        return None
    try:
        return load_scene(path)
    except SceneError as e:
        raise CliError("--scene", str(e)) from None


def _starts(text: str | None, scene: SceneTruth | None, count: int) -> list[tuple[float, float]]:
    if text is None:
        return [default_start(scene, k) for k in range(count)]
    if count != 1:
        raise CliError("--start", "only with --count 1 (several vehicles use the scene's starts)")
    x, y = _floats("--start", text, 2, "X,Y in metres")
    if scene is not None and not (0 <= x < scene.width_m and 0 <= y < scene.height_m):
        raise CliError("--start", f"expected a point on the {scene.width_m:g} x "
                                  f"{scene.height_m:g} m scene, got {text!r}")
    return [(x, y)]


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["detector"]:
        from vehicle_sim import detector

        return detector.main(argv[1:])
    args = build_parser().parse_args(argv)
    if args.version:
        from vehicle_sim import __version__

        print(__version__)
        return 0
    try:
        cfg, speedup = config_from_args(args)
    except CliError as e:
        print(f"vehicle-sim: error: {e}", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="vehicle-sim: %(levelname)s: %(message)s")
    try:
        asyncio.run(_serve(cfg, speedup))
    except OSError as e:
        print(f"vehicle-sim: error: --connect: cannot open {cfg.conns[0]}: {e.strerror or e}",
              file=sys.stderr)
        return 2
    return 0


async def _serve(cfg: SimConfig, speedup: float) -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)

    def ready(r: Running) -> None:
        for v in r.vehicles:
            link = next(link for link in r.links if v.sysid in link.endpoints)
            signed = "" if link.signing is None else f", signed (key id {link.signing.key.key_id})"
            companion = next((c for c in r.companion_links if v.sysid in c.endpoints), None)
            extra = "" if companion is None else f", companion {_where(companion)}"
            print(f"vehicle-sim: sysid {v.sysid} {v.autopilot.name} on {_where(link)}" + extra
                  + signed, flush=True)

    state = await run(cfg, ScaledClock(speedup), stop, ready)
    links = state.links + state.companion_links
    malformed = sum(link.malformed for link in links)
    datagrams = sum(link.datagrams for link in links)
    print(f"vehicle-sim: stopped at t={state.t_s:.1f} s simulated; {datagrams} datagrams in, "
          f"{malformed} malformed" + _signing_summary(state), flush=True)


def _where(link) -> str:
    host, port = link.bound
    out = f"{link.spec.mode}:{host}:{port}"
    return out + (f" -> {link.spec.host}:{link.spec.port}" if link.spec.mode == "udpout" else "")


def _signing_summary(state: Running) -> str:
    """``; signing: ...`` totals over the links (empty without signing)."""
    stats = [link.signing.stats for link in state.links + state.companion_links
             if link.signing is not None]
    if not stats:
        return ""
    total = {k: sum(getattr(s, k) for s in stats)
             for k in ("signed_in", "untrusted", "unsigned", "bad_signature", "replayed",
                       "signed_out")}
    rejected = sum(s.rejected for s in stats)
    invalid = total["unsigned"] + total["bad_signature"] + total["replayed"]
    return (f"; signing: {total['signed_in']} signed in, {total['signed_out']} signed out, "
            f"{invalid} without a valid signature ({total['unsigned']} unsigned, "
            f"{total['bad_signature']} wrongly signed, {total['replayed']} replayed): "
            f"{total['untrusted']} HEARTBEAT/RADIO_STATUS kept as presence only, "
            f"{rejected} rejected")


if __name__ == "__main__":
    sys.exit(main())

