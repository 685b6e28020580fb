"""``vehicle-sim detector``: a companion-computer camera and target detector.

    vehicle-sim detector --scene SCENE.npz --connect CONN [--sysid N] [--component 100]
                         [--home LAT,LON,ALT] [--fov DEG] [--seed S] [--p-detect P]
                         [--rate HZ] [--speedup K] [--signing-key-file PATH]

It attaches to any autopilot (vehicle_sim, ArduPilot SITL, PX4 SITL) on a link of its
own: ``tcp:HOST:PORT`` (a client that connects with retries and reconnects: ArduPilot
SITL's SERIAL1 is a TCP server on 5762 + 10 * instance), ``udpin:HOST:PORT`` (listens and
answers whoever sends to it: PX4 SITL's onboard camera link sends from 14280 + N to
14030 + N) or ``udpout:HOST:PORT``.

- It sends its own HEARTBEAT at 1 Hz (MAV_TYPE_CAMERA, MAV_AUTOPILOT_INVALID) as system
  ``--sysid`` (without it: the system of the first autopilot HEARTBEAT, component 1, it
  hears; until then from system 0, so that a UDP peer that answers only those who
  sent to it, such as vehicle-sim's ``udpin``, hears it), component ``--component``.
- It asks for the vehicle's position on its own link with MAV_CMD_SET_MESSAGE_INTERVAL
  (GLOBAL_POSITION_INT at ``--rate`` Hz), again every ``REQUEST_EVERY_S`` until the
  stream comes and whenever it stops for ``STREAM_LOST_S`` (ArduPilot's rates are per
  link and start at 0; ArduPilot sends nothing to a link that has not received anything).
- Each GLOBAL_POSITION_INT from component 1 of the vehicle is a camera frame: the
  position goes to the scene frame with ``--home`` (the WGS84 of the scene origin), the
  height above the ground below is the AMSL altitude minus the scene's ground there
  (``scene.ground_m``), and the footprint and edge rule are the built-in camera's
  (``camera.footprint_side_m``, ``camera.targets_in_footprint``).
- Each detected target is reported with CAMERA_TRACKING_GEO_STATUS by the same
  ``detection.DetectionReporter`` as the built-in camera. ``--p-detect`` < 1 misses a
  target in view with probability 1 - P per frame, seeded by ``--seed``.
- ``--signing-key-file``: every frame it sends is signed (``vehicle_sim.signing``), and
  only correctly signed messages are used (needed when ArduPilot has signing on: it
  then drops unsigned input on SERIAL1).

Time is the injected clock (``--speedup K``: K times the wall clock, to keep the
reporting rule's 4 Hz / 3 s in step with a ``vehicle-sim --speedup K``). Bad flags are
one line naming the flag, exit 2; SIGINT and SIGTERM stop it with a summary line (exit 0).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.camera import footprint_side_m, targets_in_footprint
from vehicle_sim.clock import Clock, ScaledClock, unix_time_s
from vehicle_sim.detection import DetectionReporter, Target
from vehicle_sim.geo import DEFAULT_ORIGIN, GeoOrigin
from vehicle_sim.scene import SceneError, SceneTruth, load_scene
from vehicle_sim.signing import LinkSigning, SigningKeyError, TimestampStore, load_key
from vehicle_sim.transport import ConnSpec, TcpClientLink, UdpLink, parse_any_conn

M = mavlink
log = logging.getLogger("vehicle_sim")
PROG = "vehicle-sim detector"
REQUEST_EVERY_S = 2.0
STREAM_LOST_S = 3.0
TICK_S = 0.05
#: the signing link id of the detector's frames
SIGNING_LINK_ID = 100


class _Writer:
    def __init__(self, detector: Detector) -> None:
        self._d = detector

    def write(self, buf: bytes) -> None:
        self._d.link_send(bytes(buf))


class Detector:
    def __init__(self, *, scene: SceneTruth, geo: GeoOrigin = DEFAULT_ORIGIN,
                 fov_deg: float = 90.0, sysid: int | None = None, component: int = 100,
                 rate_hz: float = 10.0, p_detect: float = 1.0, seed: int = 0) -> None:
        self.scene = scene
        self.geo = geo
        self.fov_deg = fov_deg
        self.sysid = sysid
        self.component = component
        self.rate_hz = rate_hz
        self.link_send = lambda buf: None
        self.mav = M.MAVLink(_Writer(self), srcSystem=sysid or 0, srcComponent=component)
        self._camera_enu = (0.0, 0.0, 0.0)
        self.reporter = DetectionReporter(self.mav.send, geo, lambda: self._camera_enu,
                                          p_detect=p_detect, seed=seed)
        self.positions = 0
        self.position_t_s: float | None = None
        self._next_request_s = 0.0
        self._next_heartbeat_s = 0.0
        self.requests_sent = 0

    # ----- incoming ---------------------------------------------------------------
    def on_message(self, msg, t_s: float) -> None:
        name = msg.get_type()
        if name == "HEARTBEAT" and self.sysid is None and msg.get_srcComponent() == 1 \
                and msg.autopilot != M.MAV_AUTOPILOT_INVALID:
            self.sysid = msg.get_srcSystem()
            self.mav.srcSystem = self.sysid
            log.info("following system %d", self.sysid)
        if name != "GLOBAL_POSITION_INT" or self.sysid is None:
            return
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (self.sysid, 1):
            return
        if msg.lat == 0 and msg.lon == 0:
            return  # ArduPilot's stale zeros before its EKF has an origin
        self.positions += 1
        self.position_t_s = t_s
        self.frame(t_s, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)

    def frame(self, t_s: float, lat: float, lon: float, alt_m: float) -> list[Target]:
        """One camera frame at this WGS84 position; returns the new detections."""
        x, y, u = self.geo.wgs84_to_enu(lat, lon, alt_m)
        self._camera_enu = (x, y, u)
        height = u - self.scene.ground_m(x, y)
        side = footprint_side_m(height, self.fov_deg)
        in_view = []
        for k in targets_in_footprint(self.scene.targets_xy_m, self.scene.cell_m, x, y, side):
            tx, ty = (float(v) for v in self.scene.targets_xy_m[int(k)])
            in_view.append(Target(index=int(k), x_m=tx, y_m=ty, z_m=self.scene.ground_m(tx, ty)))
        return self.reporter.frame(t_s, in_view)

    # ----- outgoing ---------------------------------------------------------------
    def tick(self, t_s: float) -> None:
        if t_s >= self._next_heartbeat_s:
            self._next_heartbeat_s = t_s + 1.0
            self.mav.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID,
                                                      0, 0, M.MAV_STATE_ACTIVE, 3))
        if self.sysid is None:
            return
        streaming = self.position_t_s is not None and t_s - self.position_t_s < STREAM_LOST_S
        if not streaming and t_s >= self._next_request_s:
            self._next_request_s = t_s + REQUEST_EVERY_S
            self.requests_sent += 1
            self.mav.send(M.MAVLink_command_long_message(
                self.sysid, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e6 / self.rate_hz, 0, 0, 0, 0, 0))
        self.reporter.tick(t_s)

    def summary(self) -> str:
        targets = ", ".join(str(k) for k in self.reporter.reported) or "none"
        return (f"{len(self.reporter.reported)} detections reported (targets {targets}), "
                f"{self.positions} position messages received, "
                f"{self.reporter.reports_sent} reports sent")


async def serve(det: Detector, spec: ConnSpec, clock: Clock, stop: asyncio.Event, *,
                signing: LinkSigning | None = None, on_ready=None) -> None:
    """Run the detector on its link until ``stop``."""
    tasks = []
    if spec.mode == "tcp":
        link = TcpClientLink(spec, clock.now, det.on_message, signing=signing)
        tasks.append(asyncio.ensure_future(link.run(stop)))
        where = str(spec)
    else:
        link = await UdpLink(spec, clock.now, signing=signing, on_message=det.on_message).open()
        host, port = link.bound
        where = f"{spec.mode}:{host}:{port}"
    det.link_send = link.send
    if on_ready is not None:
        on_ready(where)
    try:
        while not stop.is_set():
            det.tick(clock.now())
            await clock.sleep_until(clock.now() + TICK_S)
    finally:
        link.close()
        for task in tasks:
            await task


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit code 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="a companion camera/detector for any MAVLink autopilot")
    a = p.add_argument
    a("--scene", type=str, default=None, help="scene .npz: the true targets (required)")
    a("--connect", type=str, default=None,
      help="tcp:HOST:PORT, udpin:HOST:PORT or udpout:HOST:PORT (required)")
    a("--sysid", type=str, default=None, help="the vehicle's system id (default: the first "
                                               "autopilot heard)")
    a("--component", type=str, default="100", help="this component's id, 1..255")
    a("--home", type=str, default=None, help="LAT,LON,ALT of the scene origin")
    a("--fov", type=str, default="90", help="camera field of view, degrees (0, 179]")
    a("--seed", type=str, default="0", help="seed for --p-detect")
    a("--p-detect", type=str, default="1.0", help="detection probability per frame (0, 1]")
    a("--rate", type=str, default="10", help="GLOBAL_POSITION_INT rate to ask for, Hz")
    a("--speedup", type=str, default="1", help="the clock: K times the wall clock")
    a("--signing-key-file", type=str, default=None, metavar="PATH",
      help="sign every frame with this key (64 hex characters); use only signed input")
    a("--verbose", "-v", action="store_true", help="log debug messages")
    return p


def _config(args) -> tuple[Detector, ConnSpec, float, LinkSigning | None]:
    from vehicle_sim.cli import CliError, _float, _home, _int

    if args.scene is None:
        raise CliError("--scene", "required (the scene whose targets the camera sees)")
    try:
        scene = load_scene(args.scene)
    except SceneError as e:
        raise CliError("--scene", str(e)) from None
    if args.connect is None:
        raise CliError("--connect", "required (tcp:HOST:PORT, udpin:HOST:PORT or "
                                    "udpout:HOST:PORT)")
    try:
        spec = parse_any_conn(args.connect)
    except ValueError as e:
        raise CliError("--connect", str(e)) from None
    sysid = None if args.sysid is None else _int("--sysid", args.sysid, 1, 255)
    component = _int("--component", args.component, 1, 255)
    fov = _float("--fov", args.fov, lo=0.0, hi=179.0, strict_lo=True, what="degrees in (0, 179]")
    seed = _int("--seed", args.seed, 0, 2**31 - 1)
    p_detect = _float("--p-detect", args.p_detect, lo=0.0, hi=1.0, strict_lo=True,
                      what="a probability in (0, 1]")
    rate = _float("--rate", args.rate, lo=0.0, hi=50.0, strict_lo=True,
                  what="a rate in Hz in (0, 50]")
    speedup = _float("--speedup", args.speedup, lo=0.0, hi=1000.0, strict_lo=True,
                     what="a number > 0 and <= 1000")
    signing = None
    if args.signing_key_file is not None:
        try:
            path = Path(args.signing_key_file)
            signing = LinkSigning(load_key(path), TimestampStore.beside(path, unix_now=unix_time_s),
                                  link_id=SIGNING_LINK_ID)
        except SigningKeyError as e:
            raise CliError("--signing-key-file", str(e)) from None
    det = Detector(scene=scene, geo=_home(args.home), fov_deg=fov, sysid=sysid,
                   component=component, rate_hz=rate, p_detect=p_detect, seed=seed)
    return det, spec, speedup, signing


def main(argv: Sequence[str] | None = None) -> int:
    from vehicle_sim.cli import CliError

    args = build_parser().parse_args(argv)
    try:
        det, spec, speedup, signing = _config(args)
    except CliError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="vehicle-sim detector: %(levelname)s: %(message)s")

    async def run() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)

        def ready(where: str) -> None:
            who = f"system {det.sysid}" if det.sysid else "the first autopilot heard"
            print(f"{PROG}: component {det.component} of {who} on {where}", flush=True)

        await serve(det, spec, ScaledClock(speedup), stop, signing=signing, on_ready=ready)

    try:
        asyncio.run(run())
    except OSError as e:
        print(f"{PROG}: error: --connect: cannot open {spec}: {e.strerror or e}",
              file=sys.stderr)
        return 2
    print(f"{PROG}: stopped; {det.summary()}", flush=True)
    return 0
