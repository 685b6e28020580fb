"""Start and stop real autopilot firmware (SITL) for a mission: ArduCopter or PX4 (SIH).

One :class:`SitlFleet` runs ``count`` instances of one autopilot, instance ``k`` as SITL
instance ``N = first_instance + k`` (every port moves with ``N``), at its own home, with
its own MAVLink system id, extra parameters and a fresh working folder under
``base_dir``; its console goes to ``<workdir>/console.log`` and the firmware's own logs
stay in the folder for the report::

    with SitlFleet.for_mission(mission, autopilot="px4", speedup=4, base_dir=out) as fleet:
        fleet.ground_connection(0)     # "udpin:127.0.0.1:14540"
        fleet.companion_connection(0)  # "udpin:127.0.0.1:14030"

``async with`` works too (the instances spawn at once and their boot is awaited).

Ports of instance N (loopback; the firmware binds 0.0.0.0):

- ArduCopter: SERIAL0, the ground, is a TCP server on ``5760+10N`` (the firmware does not
  boot until a client connects; :meth:`SitlFleet.start` connects once and lets go, so the
  boot starts at once), or with ``udp=True`` it sends to ``udpin:127.0.0.1:15760+10N``.
  SERIAL1 and SERIAL2, the companions, are TCP ``5762``/``5763+10N``; UDP ``5501+10N`` is
  the simulator's RC input. ArduPilot sends a link nothing until that link has sent it
  something, and no telemetry until streams are requested.
- PX4: the onboard link listens on UDP ``14580+N`` and sends to ``14540+N`` (the
  ground); the camera link listens on ``14280+N`` and sends to ``14030+N`` (a companion
  detector binds it; 4000 B/s); the GCS link ``18570+N`` sends to ``14550`` (shared);
  the gimbal ``13030+N`` and SIH display ``19450+N`` links. N is 0..9.

Binaries come from ``$GCS_SITL_DIR`` (default ``../shared/sitl`` next to the repository):
``arducopter`` and ``copter.parm``; ``px4/bin/px4`` and ``px4/etc``. The PX4 module
files there may be flattened symlinks (3-byte text files saying "px4"); the fleet
builds a private root ``base_dir/px4-root`` with ``bin/px4-<module> -> px4`` symlinks and
starts PX4 from it.

Every process runs in its own process group (new session) and gets SIGTERM, then SIGKILL
after ``stop_timeout_s``, on :meth:`SitlFleet.stop`, at interpreter exit, and (Linux,
``die_with_parent``) when the thread that started it dies.
"""

from __future__ import annotations

import asyncio
import atexit
import contextlib
import ctypes
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import time
import weakref
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

AUTOPILOTS = ("ardupilot", "px4")
#: where the binaries are, unless $GCS_SITL_DIR says otherwise: next to the repository
DEFAULT_SITL_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "sitl"
SITL_DIR_ENV = "GCS_SITL_DIR"
WHERE_TO_GET = {
    "ardupilot": "build it from ArduPilot (./waf configure --board sitl && ./waf copter; "
                 "copter.parm is Tools/autotest/default_params/copter.parm)",
    "px4": "build it from PX4-Autopilot (make px4_sitl_default; bin/ and etc/ of "
           "build/px4_sitl_default)",
}
WHERE_DIR = ("and set GCS_SITL_DIR to the folder holding arducopter, copter.parm and px4/ "
             "(default ../shared/sitl next to the repository; see docs/sitl.md)")
PX4_AUTOSTART_SIH_QUAD = 10040
PX4_MAX_INSTANCE = 9  # above 9 PX4 sends every onboard link to 14549
ARDUPILOT_MAX_INSTANCE = 99
MAX_SPEEDUP = 100.0
_PARAM_NAME = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")
_PR_SET_PDEATHSIG = 1


class SitlError(RuntimeError):
    """A SITL fleet that cannot start; the text is one line for an operator."""


class SitlNotFound(SitlError):
    """The firmware binaries (or a tool they need) are not where we look."""


class SitlPortBusy(SitlError):
    """A port an instance would bind is already taken."""


class SitlStartError(SitlError):
    """An instance died or did not come up while booting."""


@dataclass(frozen=True)
class Home:
    """A WGS84 start position: degrees, metres AMSL, heading in degrees from north."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    heading_deg: float = 0.0


@dataclass(frozen=True)
class Port:
    proto: str  # "tcp" or "udp"
    port: int
    what: str


def sitl_dir() -> Path:
    """``$GCS_SITL_DIR``, else ``../shared/sitl`` relative to the repository root."""
    env = os.environ.get(SITL_DIR_ENV)
    return Path(env).expanduser() if env else DEFAULT_SITL_DIR


def check_binaries(autopilot: str, root: Path | None = None) -> Path:
    """The SITL folder, if it holds what ``autopilot`` needs; else :class:`SitlNotFound`."""
    root = sitl_dir() if root is None else Path(root)
    if autopilot == "ardupilot":
        need = [root / "arducopter", root / "copter.parm"]
    elif autopilot == "px4":
        need = [root / "px4" / "bin" / "px4", root / "px4" / "etc" / "init.d-posix" / "rcS"]
    else:
        raise SitlError(f"autopilot: expected one of {', '.join(AUTOPILOTS)}, got {autopilot!r}")
    for p in need:
        if not p.is_file():
            raise SitlNotFound(f"{autopilot} SITL not found: {p} is missing; "
                               f"{WHERE_TO_GET[autopilot]} {WHERE_DIR}")
    if not os.access(need[0], os.X_OK):
        raise SitlNotFound(f"{autopilot} SITL: {need[0]} is not executable; "
                           f"{WHERE_TO_GET[autopilot]} {WHERE_DIR}")
    if autopilot == "px4" and shutil.which("bc") is None:
        raise SitlNotFound("px4 SITL needs bc (its start script computes the speed factor "
                           "with it): install bc (apt-get install bc)")
    return root


def mission_homes(mission: Any, heading_deg: float = 0.0) -> list[Home]:
    """Each vehicle's home: the mission origin moved by its start point (ENU, on the ground)."""
    from gcs.geo import GeoOrigin

    lat0, lon0, alt0 = mission.origin
    geo = GeoOrigin(lat_deg=lat0, lon_deg=lon0, alt_m=alt0)
    homes = []
    for v in mission.vehicles:
        lat, lon, alt = geo.enu_to_wgs84(v.start_xy_m[0], v.start_xy_m[1], 0.0)
        homes.append(Home(lat, lon, alt, heading_deg))
    return homes


def instance_ports(autopilot: str, n: int, *, udp: bool = False) -> list[Port]:
    """The ports SITL instance ``n`` binds (the ground's and companion's are not among them)."""
    if autopilot == "ardupilot":
        base = 10 * n
        ports = [] if udp else [Port("tcp", 5760 + base, "SERIAL0 (ground)")]
        return ports + [Port("tcp", 5762 + base, "SERIAL1 (companion)"),
                        Port("tcp", 5763 + base, "SERIAL2 (companion)"),
                        Port("udp", 5501 + base, "SITL RC input")]
    return [Port("udp", 18570 + n, "GCS link"), Port("udp", 14580 + n, "onboard link"),
            Port("udp", 14280 + n, "camera link"), Port("udp", 13030 + n, "gimbal link"),
            Port("udp", 19450 + n, "SIH display link")]


def port_free(proto: str, port: int) -> bool:
    """Whether ``port`` can be bound on all interfaces now (TCP with SO_REUSEADDR, as the
    firmware does, so connections left in TIME_WAIT do not count)."""
    kind = socket.SOCK_STREAM if proto == "tcp" else socket.SOCK_DGRAM
    with socket.socket(socket.AF_INET, kind) as s:
        if proto == "tcp":
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def cpu_seconds(pid: int) -> float:
    """User plus system CPU seconds of process ``pid`` so far (all its threads)."""
    fields_ = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields_[11]) + int(fields_[12])) / os.sysconf("SC_CLK_TCK")


def _check_params(params: Mapping[str, float]) -> dict[str, float]:
    out = {}
    for name, value in params.items():
        if not isinstance(name, str) or not _PARAM_NAME.match(name):
            raise SitlError(f"params: expected a parameter name of up to 16 capitals, digits "
                            f"and _, got {name!r}")
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
                value):
            raise SitlError(f"params: {name}: expected a finite number, got {value!r}")
        out[name] = float(value)
    return out


def _number(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def _die_with_parent() -> None:  # runs in the child between fork and exec
    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def px4_root(shared_px4: Path, root: Path) -> Path:
    """A private PX4 root: ``bin/px4`` and one ``bin/px4-<module> -> px4`` symlink per
    module (the shared folder's may be flattened into 3-byte "px4" text files, which the
    start script cannot run), other files such as ``px4-alias.sh`` copied, ``etc``
    linked. Idempotent."""
    bin_dir = root / "bin"
    bin_dir.mkdir(parents=True, exist_ok=True)
    src_bin = shared_px4 / "bin"

    def link(path: Path, target: str | Path) -> None:
        if path.is_symlink() or path.exists():
            path.unlink()
        path.symlink_to(target)

    link(bin_dir / "px4", (src_bin / "px4").resolve())
    for f in sorted(src_bin.glob("px4-*")):
        dest = bin_dir / f.name
        if f.is_symlink() or (f.is_file() and f.stat().st_size < 16
                              and f.read_bytes().strip() == b"px4"):
            link(dest, "px4")
        elif f.is_file():
            if dest.is_symlink():
                dest.unlink()
            shutil.copyfile(f, dest)
            dest.chmod(0o755)
    link(root / "etc", (shared_px4 / "etc").resolve())
    return root


@dataclass
class SitlInstance:
    """One running (or stopped) SITL process."""

    index: int  # k: its place in the fleet
    instance: int  # N: the SITL instance number its ports derive from
    sysid: int
    home: Home
    workdir: Path
    ground: str  # the ground's connection string
    companion: str  # a companion detector's connection string
    argv: list[str] = field(default_factory=list)
    process: subprocess.Popen | None = None
    started_wall: float | None = None
    ready_wall: float | None = None
    _log: IO[bytes] | None = field(default=None, repr=False)
    _kick: _Kick | None = field(default=None, repr=False)
    _stopped: bool = field(default=False, repr=False)

    @property
    def log_path(self) -> Path:
        return self.workdir / "console.log"

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def last_log_line(self) -> str:
        lines = [ln.strip() for ln in self.log_text().splitlines() if ln.strip()]
        return lines[-1] if lines else "(empty log)"


class SitlFleet:
    """``count`` SITL instances of one autopilot (see the module's docstring).

    ``homes``: one :class:`Home` (or ``(lat, lon, alt[, heading])``) per instance, or
    None for PX4's default home (Zurich) for all. ``sysids``: the MAVLink system id of
    each instance (default ``k + 1``). ``params``: extra parameters, one mapping for
    all or one per instance (ArduPilot: a ``.parm`` file loaded after ``copter.parm``;
    PX4: ``PX4_PARAM_<NAME>`` set after the airframe). ``udp``: ArduPilot's SERIAL0 as a
    UDP client instead of a TCP server. ``names``: the working folders' names under
    ``base_dir`` (default ``<autopilot>-<N>``); each must be new or empty.
    """

    def __init__(self, autopilot: str, count: int | None = None, *,
                 base_dir: str | os.PathLike[str],
                 homes: Sequence[Home | Sequence[float]] | None = None,
                 sysids: Sequence[int] | None = None, speedup: float = 1.0,
                 first_instance: int = 0,
                 params: Mapping[str, float] | Sequence[Mapping[str, float]] | None = None,
                 udp: bool = False, names: Sequence[str] | None = None,
                 sitl_root: str | os.PathLike[str] | None = None,
                 boot_timeout_s: float = 60.0, stop_timeout_s: float = 5.0,
                 kick: bool = True, die_with_parent: bool = True) -> None:
        if autopilot not in AUTOPILOTS:
            raise SitlError(f"autopilot: expected one of {', '.join(AUTOPILOTS)}, "
                            f"got {autopilot!r}")
        if count is None:
            count = len(homes) if homes is not None else 1
        if not isinstance(count, int) or count < 1:
            raise SitlError(f"count: expected a positive integer, got {count!r}")
        if homes is not None and len(homes) != count:
            raise SitlError(f"homes: expected {count} (one per instance), got {len(homes)}")
        if not (isinstance(speedup, int | float) and 0 < speedup <= MAX_SPEEDUP):
            raise SitlError(f"speedup: expected a number in (0, {MAX_SPEEDUP:g}], "
                            f"got {speedup!r}")
        top = PX4_MAX_INSTANCE if autopilot == "px4" else ARDUPILOT_MAX_INSTANCE
        if not (first_instance >= 0 and first_instance + count - 1 <= top):
            raise SitlError(f"instances {first_instance}..{first_instance + count - 1}: "
                            f"{autopilot} SITL instances must be within 0..{top}")
        if sysids is not None and (len(sysids) != count or any(
                not isinstance(s, int) or not 1 <= s <= 254 for s in sysids)
                or len(set(sysids)) != count):
            raise SitlError(f"sysids: expected {count} distinct integers from 1 to 254, "
                            f"got {list(sysids)!r}")
        if names is not None and (len(names) != count or len(set(names)) != count):
            raise SitlError(f"names: expected {count} distinct folder names")
        if isinstance(params, Mapping) or params is None:
            per = [_check_params(params or {})] * count
        else:
            if len(params) != count:
                raise SitlError(f"params: expected one mapping or {count}, got {len(params)}")
            per = [_check_params(p) for p in params]
        self.autopilot = autopilot
        self.count = count
        self.speedup = float(speedup)
        self.first_instance = first_instance
        self.udp = bool(udp) and autopilot == "ardupilot"
        self.base_dir = Path(base_dir)
        self.sitl_root = None if sitl_root is None else Path(sitl_root)
        self.boot_timeout_s = boot_timeout_s
        self.stop_timeout_s = stop_timeout_s
        self.kick = kick
        self.die_with_parent = die_with_parent
        self.params = per
        hs = [Home(*h) if not isinstance(h, Home) else h for h in homes] if homes else [
            Home(47.397742, 8.545594, 488.0)] * count
        ids = list(sysids) if sysids is not None else [k + 1 for k in range(count)]
        dirs = list(names) if names is not None else [
            f"{autopilot}-{first_instance + k}" for k in range(count)]
        self.instances = [
            SitlInstance(index=k, instance=first_instance + k, sysid=ids[k], home=hs[k],
                         workdir=self.base_dir / dirs[k],
                         ground=self._ground(first_instance + k),
                         companion=self._companion(first_instance + k))
            for k in range(count)]

    @classmethod
    def for_mission(cls, mission: Any, *, autopilot: str | None = None, **kw: Any) -> SitlFleet:
        """One instance per mission vehicle, at its start point, with its id as sysid, in
        folder ``vehicle-<id>``. ``autopilot`` defaults to ardupilot if every vehicle says
        ``autopilot = "ardupilot"``, else px4."""
        if autopilot is None:
            autopilot = default_autopilot(mission)
        kw.setdefault("names", [f"vehicle-{v.id}" for v in mission.vehicles])
        return cls(autopilot, len(mission.vehicles), homes=mission_homes(mission),
                   sysids=[v.id for v in mission.vehicles], **kw)

    # ------------------------------------------------------------------ connections

    def _ground(self, n: int) -> str:
        if self.autopilot == "px4":
            return f"udpin:127.0.0.1:{14540 + n}"
        if self.udp:
            return f"udpin:127.0.0.1:{15760 + 10 * n}"
        return f"tcp:127.0.0.1:{5760 + 10 * n}"

    def _companion(self, n: int) -> str:
        if self.autopilot == "px4":
            return f"udpin:127.0.0.1:{14030 + n}"
        return f"tcp:127.0.0.1:{5762 + 10 * n}"

    def ground_connection(self, k: int) -> str:
        """The connection string the ground uses for instance ``k`` (0-based)."""
        return self.instances[k].ground

    def companion_connection(self, k: int) -> str:
        """The connection string a companion (detector) uses for instance ``k``."""
        return self.instances[k].companion

    def ports(self, k: int) -> list[Port]:
        """The ports instance ``k`` binds."""
        return instance_ports(self.autopilot, self.instances[k].instance, udp=self.udp)

    def __len__(self) -> int:
        return self.count

    def __iter__(self) -> Iterator[SitlInstance]:
        return iter(self.instances)

    # ------------------------------------------------------------------ start

    def check(self) -> Path:
        """Binaries present and every port free; the SITL folder (no process started)."""
        root = check_binaries(self.autopilot, self.sitl_root)
        if self.autopilot == "ardupilot" and "," in str(root):
            raise SitlError(f"{root}: ArduPilot's --defaults cannot take a path with a comma")
        for k, inst in enumerate(self.instances):
            for p in self.ports(k):
                if not port_free(p.proto, p.port):
                    raise SitlPortBusy(
                        f"port {p.port}/{p.proto} ({self.autopilot} instance {inst.instance} "
                        f"{p.what}) is in use: stop what holds it or use other instances")
        return root

    def spawn(self) -> SitlFleet:
        """Check, then start every process without waiting for it to boot."""
        if any(i.process is not None for i in self.instances):
            raise SitlError("this fleet was started already")
        root = self.check()
        self.base_dir.mkdir(parents=True, exist_ok=True)
        for inst in self.instances:
            if inst.workdir.exists() and any(inst.workdir.iterdir()):
                raise SitlError(f"{inst.workdir} holds a previous run; use a new base folder")
        _LIVE.add(self)
        try:
            proot = (px4_root(root / "px4", self.base_dir / "px4-root")
                     if self.autopilot == "px4" else None)
            for k, inst in enumerate(self.instances):
                inst.workdir.mkdir(parents=True, exist_ok=True)
                argv, env, cwd = (self._px4_cmd(inst, proot, k) if proot is not None
                                  else self._ardupilot_cmd(inst, root, k))
                inst.argv = argv
                inst._log = open(inst.log_path, "ab")  # noqa: SIM115 - closed in stop()
                inst._log.write(("$ " + " ".join(argv) + "\n").encode())
                inst._log.flush()
                inst.started_wall = time.monotonic()
                inst.process = subprocess.Popen(
                    argv, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=inst._log,
                    stderr=subprocess.STDOUT, start_new_session=True,
                    preexec_fn=_die_with_parent if self.die_with_parent else None)
        except BaseException:
            self.stop()
            raise
        return self

    def _ardupilot_cmd(self, inst: SitlInstance, root: Path,
                       k: int) -> tuple[list[str], dict[str, str], Path]:
        defaults = str((root / "copter.parm").resolve())
        if self.params[k]:
            parm = inst.workdir / "extra.parm"
            parm.write_text("".join(f"{n} {_number(v)}\n" for n, v in self.params[k].items()))
            defaults += "," + str(parm.resolve())
        h = inst.home
        argv = [str((root / "arducopter").resolve()), "--model", "quad",
                "--speedup", _number(self.speedup), "-I", str(inst.instance),
                "--home", f"{h.lat_deg:.8f},{h.lon_deg:.8f},{h.alt_m:.3f},{h.heading_deg:g}",
                "--defaults", defaults, "-w", "--sysid", str(inst.sysid)]
        if self.udp:
            argv += ["--serial0", f"udpclient:127.0.0.1:{15760 + 10 * inst.instance}"]
        return argv, dict(os.environ), inst.workdir

    def _px4_cmd(self, inst: SitlInstance, proot: Path,
                 k: int) -> tuple[list[str], dict[str, str], Path]:
        env = {n: v for n, v in os.environ.items() if not n.startswith("PX4_")}
        h = inst.home
        env.update(PX4_SYS_AUTOSTART=str(PX4_AUTOSTART_SIH_QUAD), PX4_SIMULATOR="sihsim",
                   PX4_SIM_SPEED_FACTOR=_number(self.speedup),
                   PX4_HOME_LAT=f"{h.lat_deg:.8f}", PX4_HOME_LON=f"{h.lon_deg:.8f}",
                   PX4_HOME_ALT=f"{h.alt_m:.3f}", PX4_PARAM_MAV_SYS_ID=str(inst.sysid))
        for name, value in self.params[k].items():
            env[f"PX4_PARAM_{name}"] = _number(value)
        argv = ["./bin/px4", "-d", "-i", str(inst.instance), "-w", str(inst.workdir.resolve()),
                "-s", "etc/init.d-posix/rcS", str((proot / "etc").absolute())]
        return argv, env, proot

    def _poll(self, inst: SitlInstance) -> bool:
        """One non-blocking look at a booting instance: True once it is up."""
        if inst.ready_wall is not None:
            return True
        if not inst.alive():
            code = None if inst.process is None else inst.process.returncode
            raise SitlStartError(f"{self.autopilot} instance {inst.instance} exited while "
                                 f"booting (code {code}): {inst.last_log_line()} "
                                 f"(log {inst.log_path})")
        text = inst.log_text()
        if self.autopilot == "px4":
            if "Startup script returned with return value" in text:
                raise SitlStartError(f"px4 instance {inst.instance}: its start script "
                                     f"failed: see {inst.log_path}")
            up = "Startup script returned successfully" in text
        else:
            m = re.search(r"bind failed on port (\d+)", text)
            if m:
                raise SitlPortBusy(f"port {m.group(1)}/tcp (ardupilot instance "
                                   f"{inst.instance}) is in use: bind failed")
            if self.udp:
                up = "SERIAL2 on TCP port" in text
            elif self.kick:
                if inst._kick is None:
                    inst._kick = _Kick(5760 + 10 * inst.instance)
                up = inst._kick.poll()
            else:
                up = "Waiting for connection" in text
        if up:
            inst.ready_wall = time.monotonic()
        return up

    def _timed_out(self) -> SitlStartError | None:
        now = time.monotonic()
        for inst in self.instances:
            if inst.ready_wall is None and now - (inst.started_wall or now) > self.boot_timeout_s:
                return SitlStartError(
                    f"{self.autopilot} instance {inst.instance} did not boot within "
                    f"{self.boot_timeout_s:g} s: {inst.last_log_line()} (log {inst.log_path})")
        return None

    def wait_ready(self) -> SitlFleet:
        """Block until every instance is up (PX4: start script done; ArduPilot: SERIAL2
        bound, i.e. booting), or stop them all and raise :class:`SitlStartError`."""
        try:
            while not all([self._poll(i) for i in self.instances]):
                err = self._timed_out()
                if err:
                    raise err
                time.sleep(0.1)
        except BaseException:
            self.stop()
            raise
        return self

    def start(self) -> SitlFleet:
        """Spawn every instance and wait until all are up."""
        return self.spawn().wait_ready()

    async def astart(self) -> SitlFleet:
        """:meth:`start` for an event loop: spawn now, await the boot."""
        self.spawn()
        try:
            while not all([self._poll(i) for i in self.instances]):
                err = self._timed_out()
                if err:
                    raise err
                await asyncio.sleep(0.1)
        except BaseException:
            self.stop()
            raise
        return self

    # ------------------------------------------------------------------ stop

    def exited(self) -> list[SitlInstance]:
        """Started instances whose process has ended."""
        return [i for i in self.instances if i.process is not None and not i.alive()]

    def stop(self) -> None:
        """SIGTERM every process group, SIGKILL whatever is left after
        ``stop_timeout_s``, reap them and close the logs. Safe to call twice."""
        started = [i for i in self.instances if i.process is not None and not i._stopped]
        for inst in started:
            if inst._kick is not None:
                inst._kick.close()
            _signal_group(inst.process, signal.SIGTERM)
        deadline = time.monotonic() + self.stop_timeout_s
        for inst in started:
            with contextlib.suppress(subprocess.TimeoutExpired):
                inst.process.wait(max(0.0, deadline - time.monotonic()))
        for inst in started:
            _signal_group(inst.process, signal.SIGKILL)  # stragglers in the group too
            with contextlib.suppress(subprocess.TimeoutExpired):
                inst.process.wait(5.0)
            inst._stopped = True
            if inst._log is not None:
                inst._log.close()
                inst._log = None
        _LIVE.discard(self)

    async def astop(self) -> None:
        await asyncio.to_thread(self.stop)

    def __enter__(self) -> SitlFleet:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    async def __aenter__(self) -> SitlFleet:
        return await self.astart()

    async def __aexit__(self, *exc: object) -> None:
        await self.astop()


def default_autopilot(mission: Any) -> str:
    """ardupilot if every vehicle of the mission says so, else px4."""
    aps = {v.autopilot for v in mission.vehicles}
    return "ardupilot" if aps == {"ardupilot"} else "px4"


class _Kick:
    """A client on ArduPilot's SERIAL0 TCP server for the boot: the firmware does not
    boot until a client connects, and waits again later in the boot if that client has
    gone, so this one stays until the first MAVLink HEARTBEAT (the main loop runs), then
    lets go; the ground connects later."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.sock: socket.socket | None = None
        self.tail = b""
        self.done = False

    def poll(self) -> bool:
        if self.done:
            return True
        if self.sock is None:
            try:
                self.sock = socket.create_connection(("127.0.0.1", self.port), timeout=0.5)
            except OSError:
                return False  # not listening yet
            self.sock.setblocking(False)
        try:
            while True:
                data = self.sock.recv(65536)
                if not data:
                    break
                self.tail = (self.tail + data)[-4096:]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self.close()
            return False
        if _HEARTBEAT.search(self.tail):
            self.done = True
            self.close()
        return self.done

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


#: a MAVLink 2 (magic 0xFD, 9-byte payload, message id 0) or 1 (0xFE, 9, id 0) HEARTBEAT
_HEARTBEAT = re.compile(rb"\xfd\x09[\x00\x01].{4}\x00\x00\x00|\xfe\x09.{3}\x00", re.DOTALL)


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, sig)  # its own session: process group id == its pid


_LIVE: weakref.WeakSet[SitlFleet] = weakref.WeakSet()


@atexit.register
def _stop_all() -> None:
    for fleet in list(_LIVE):
        with contextlib.suppress(Exception):
            fleet.stop()


def wait_until(cond: Callable[[], bool], timeout_s: float, step_s: float = 0.1) -> bool:
    """Poll ``cond`` until it holds or ``timeout_s`` passes (for tests and benchmarks)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(step_s)
    return cond()
