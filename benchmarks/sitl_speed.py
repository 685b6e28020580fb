"""What speed-up real SITL firmware sustains on this machine: ArduCopter and PX4 (SIH).

Run: ``.venv/bin/python -m benchmarks.sitl_speed [--autopilots ardupilot,px4]
[--counts 1,3] [--ardupilot-speedups 5,10,20] [--px4-speedups 2,4,8] [--wall 20]
[--warmup 3] [--runs 1] [--first-instance 6] [--out F]``

Each case starts ``count`` instances through :class:`gcs.sitl.SitlFleet` at one
requested speed-up, waits ``--warmup`` wall seconds, then for ``--wall`` seconds reads
every instance's ground stream over UDP (ArduCopter with ``--serial0 udpclient``) and
records (kernel arrival time, ``time_boot_ms``) of each ATTITUDE message:
``time_boot_ms`` is simulated time, so the achieved speed-up of an instance is its
simulated seconds over the wall seconds between its first and last sample that arrived
in the window. Arrival times come from the kernel (SO_TIMESTAMPNS), so a reader that
falls behind on a saturated machine does not bias the ratio (reading the backlog left
from the warm-up, it once reported 11x of a requested 8x). ArduCopter streams nothing
until asked: it gets MAV_CMD_SET_MESSAGE_INTERVAL for ATTITUDE 20 Hz, LOCAL_POSITION_NED
and GLOBAL_POSITION_INT 10 Hz and SYS_STATUS 2 Hz (simulated time), about what a ground
asks for; PX4 sends its own onboard-link streams.
CPU per instance is its utime + stime from ``/proc/PID/stat`` over the window, in % of
one core. The readers here only scan frame headers (no pymavlink decoding), and their
own CPU is reported, as is the CPU the rest of the machine used meanwhile (``/proc/stat``
busy time minus ours): the machine may be shared, so the load average before and after
every case is recorded too. The vehicles sit on the ground, disarmed.
"""

from __future__ import annotations

import argparse
import os
import re
import selectors
import socket
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from benchmarks.machine import command_line, emit, header, int_list
from gcs.sitl import SitlFleet, cpu_seconds

ATTITUDE = 30
#: (message id, Hz of simulated time) requested from ArduCopter
ARDUPILOT_STREAMS = ((30, 20.0), (32, 10.0), (33, 10.0), (1, 2.0))
MAV_CMD_SET_MESSAGE_INTERVAL = 511


def float_list(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") \
            from None


class FrameScanner:
    """MAVLink 1/2 frames out of a byte stream (or datagrams): (message id, payload).
    Headers only, no CRC check: loopback from the firmware carries no garbage, and a
    text line ArduCopter prints on SERIAL0 before MAVLink starts is skipped."""

    def __init__(self) -> None:
        self.buf = b""

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        buf = self.buf + data
        out: list[tuple[int, bytes]] = []
        i = 0
        n = len(buf)
        while True:
            j2, j1 = buf.find(b"\xfd", i), buf.find(b"\xfe", i)
            cands = [j for j in (j2, j1) if j >= 0]
            if not cands:
                i = n
                break
            j = min(cands)
            if buf[j] == 0xFD:
                if j + 10 > n:
                    i = j
                    break
                length, incompat = buf[j + 1], buf[j + 2]
                end = j + 10 + length + 2 + (13 if incompat & 1 else 0)
                if end > n:
                    i = j
                    break
                msgid = buf[j + 7] | buf[j + 8] << 8 | buf[j + 9] << 16
                out.append((msgid, buf[j + 10:j + 10 + length]))
            else:
                if j + 6 > n:
                    i = j
                    break
                length = buf[j + 1]
                end = j + 6 + length + 2
                if end > n:
                    i = j
                    break
                out.append((buf[j + 5], buf[j + 6:j + 6 + length]))
            i = end
        self.buf = buf[i:]
        return out


def set_interval_bytes(sysid: int) -> bytes:
    """MAVLink 2 COMMAND_LONGs asking ArduCopter for ARDUPILOT_STREAMS."""
    from pymavlink.dialects.v20 import common as mav2

    enc = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    return b"".join(
        enc.command_long_encode(sysid, 1, MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid, 1e6 / hz,
                                0, 0, 0, 0, 0).pack(enc)
        for msgid, hz in ARDUPILOT_STREAMS)


@dataclass
class Reader:
    """One instance's ground stream over UDP: its ATTITUDE samples as (kernel arrival
    time, time_boot_ms), so a reader that falls behind (the machine saturated) still
    dates every message by when it arrived, not by when it was read."""

    sock: socket.socket
    request: bytes = b""  # sent to the firmware until ATTITUDE flows (ArduCopter)
    scanner: FrameScanner = field(default_factory=FrameScanner)
    samples: list[tuple[float, int]] = field(default_factory=list)
    arrivals: list[float] = field(default_factory=list)
    last_request: float = 0.0

    def read(self) -> None:
        while True:
            try:
                data, anc, _flags, addr = self.sock.recvmsg(1 << 16, 64)
            except (BlockingIOError, InterruptedError):
                return
            ts = time.time()
            for level, kind, raw in anc:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                    sec, nsec = struct.unpack("qq", raw[:16])
                    ts = sec + nsec * 1e-9
            if self.request and not self.samples and ts - self.last_request > 1.0:
                self.sock.sendto(self.request, addr)
                self.last_request = ts
            for msgid, payload in self.scanner.feed(data):
                self.arrivals.append(ts)
                if msgid == ATTITUDE and len(payload) >= 4:
                    self.samples.append((ts, struct.unpack_from("<I", payload)[0]))

    def rate(self, t0: float, t1: float) -> float | None:
        """Simulated seconds per wall second between the first and last sample that
        arrived within [t0, t1] (wall clock, time.time())."""
        win = [s for s in self.samples if t0 <= s[0] <= t1]
        if len(win) < 2 or win[-1][0] - win[0][0] < 1.0:
            return None
        (w0, b0), (w1, b1) = win[0], win[-1]
        return (b1 - b0) / 1000.0 / (w1 - w0)

    def frames(self, t0: float, t1: float) -> int:
        return sum(1 for a in self.arrivals if t0 <= a <= t1)


SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)


def open_reader(fleet: SitlFleet, k: int) -> Reader:
    """A UDP socket on instance k's ground port (ArduCopter: started with udp=True)."""
    inst = fleet.instances[k]
    kind, host, port = inst.ground.split(":")
    assert kind == "udpin", inst.ground
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
    s.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    s.bind((host, int(port)))
    s.setblocking(False)
    request = set_interval_bytes(inst.sysid) if fleet.autopilot == "ardupilot" else b""
    return Reader(s, request=request)


def busy_jiffies() -> tuple[int, int]:
    """(busy, total) CPU jiffies of the whole machine so far (/proc/stat)."""
    vals = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = vals[3] + (vals[4] if len(vals) > 4 else 0)
    return sum(vals) - idle, sum(vals)


def uptime_line() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True,
                              timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        a, b, c = os.getloadavg()
        return f"load average: {a:.2f}, {b:.2f}, {c:.2f}"


@dataclass
class Case:
    autopilot: str
    count: int
    speedup: float
    run: int


@dataclass
class Outcome:
    case: Case
    rates: list[float | None]
    cpu_pct: list[float]
    reader_cpu_pct: float
    others_cpu_pct: float
    frames_per_s: float
    load_before: float
    load_after: float
    wall_s: float


def measure(case: Case, *, wall_s: float, warmup_s: float, first_instance: int,
            base: Path) -> Outcome:
    load_before = os.getloadavg()[0]
    name = f"{case.autopilot}-{case.count}x-{case.speedup:g}-r{case.run}"
    # ArduCopter over UDP (--serial0 udpclient) so that every message has a kernel time
    fleet = SitlFleet(case.autopilot, case.count, speedup=case.speedup, udp=True,
                      first_instance=first_instance, base_dir=base / name)
    with fleet:
        readers = [open_reader(fleet, k) for k in range(case.count)]
        sel = selectors.DefaultSelector()
        for r in readers:
            sel.register(r.sock, selectors.EVENT_READ, r)

        def pump(until: float) -> None:
            while (left := until - time.monotonic()) > 0:
                for key, _ in sel.select(timeout=min(left, 0.2)):
                    key.data.read()

        pump(time.monotonic() + warmup_s)
        cpu0 = [cpu_seconds(i.pid) for i in fleet]
        me0 = time.process_time()
        busy0, total0 = busy_jiffies()
        t0, m0 = time.time(), time.monotonic()
        pump(m0 + wall_s)
        t1, elapsed = time.time(), time.monotonic() - m0
        cpu1 = [cpu_seconds(i.pid) for i in fleet]
        me1 = time.process_time()
        busy1, total1 = busy_jiffies()
        for r in readers:  # what arrived before t1 but was not read yet
            r.read()
        sel.close()
        for r in readers:
            r.sock.close()
    ncpu = os.cpu_count() or 1
    machine_busy_s = (busy1 - busy0) / max(1, total1 - total0) * ncpu * elapsed
    ours_s = sum(b - a for a, b in zip(cpu0, cpu1, strict=True)) + (me1 - me0)
    return Outcome(
        case=case, rates=[r.rate(t0, t1) for r in readers],
        cpu_pct=[100 * (b - a) / elapsed for a, b in zip(cpu0, cpu1, strict=True)],
        reader_cpu_pct=100 * (me1 - me0) / elapsed,
        others_cpu_pct=max(0.0, 100 * (machine_busy_s - ours_s) / elapsed),
        frames_per_s=sum(r.frames(t0, t1) for r in readers) / elapsed,
        load_before=load_before, load_after=os.getloadavg()[0], wall_s=elapsed)


def row(o: Outcome) -> str:
    c = o.case
    got = [r for r in o.rates if r is not None]
    if got:
        mean = sum(got) / len(got)
        rate = f"{mean:.2f}" + (f" ({min(got):.2f}-{max(got):.2f})" if len(got) > 1 else "")
        eff = f"{100 * mean / c.speedup:.0f}%"
    else:
        rate, eff = "no samples", "-"
    if len(got) < len(o.rates):
        rate += f", {len(o.rates) - len(got)} without samples"
    cpu = sum(o.cpu_pct) / len(o.cpu_pct)
    cpus = "/".join(f"{p:.0f}" for p in o.cpu_pct)
    return (f"| {c.autopilot} | {c.count} | {c.speedup:g} | {c.run} | {rate} | {eff} | "
            f"{cpu:.0f} ({cpus}) | {sum(o.cpu_pct):.0f} | {o.reader_cpu_pct:.0f} | "
            f"{o.frames_per_s:.0f} | {o.others_cpu_pct:.0f} | "
            f"{o.load_before:.2f} -> {o.load_after:.2f} |")


def report(outcomes: list[Outcome], command: str, before: str, after: str,
           wall_s: float) -> str:
    lines = [
        "# SITL speed: what speed-up ArduCopter and PX4 (SIH) sustain here",
        "",
        header(command),
        f"- uptime before: `{before}`",
        f"- uptime after: `{after}`",
        f"- window: {wall_s:g} s of wall time per case, after the warm-up; vehicles on the "
        "ground, disarmed; one reader process scanning frame headers (no decoding)",
        "",
        "achieved = simulated seconds (ATTITUDE time_boot_ms) per wall second, the mean of "
        "the instances (min-max); CPU in % of one core: per instance (each), the instances' "
        "sum, this reader, and everything else on the machine meanwhile (other engineers' "
        "work: the machine is shared). frames/s: MAVLink frames read, all instances.",
        "",
        "| autopilot | instances | requested | run | achieved | efficiency | CPU % per "
        "instance | CPU % all instances | reader CPU % | frames/s | others' CPU % | "
        "load 1-min before -> after |",
        "|---|---:|---:|---:|---|---:|---|---:|---:|---:|---:|---|",
    ]
    lines += [row(o) for o in outcomes]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--autopilots", default="ardupilot,px4")
    p.add_argument("--counts", type=int_list, default=[1, 3])
    p.add_argument("--ardupilot-speedups", type=float_list, default=[5.0, 10.0, 20.0])
    p.add_argument("--px4-speedups", type=float_list, default=[2.0, 4.0, 8.0])
    p.add_argument("--wall", type=float, default=20.0, help="measured wall seconds per case")
    p.add_argument("--warmup", type=float, default=3.0, help="wall seconds before measuring")
    p.add_argument("--runs", type=int, default=1, help="repeats of every case")
    p.add_argument("--first-instance", type=int, default=6)
    p.add_argument("--out", type=Path, help="write the markdown here (default: print it)")
    p.add_argument("--keep", type=Path, help="keep the instances' folders (logs) here")
    args = p.parse_args(argv)
    autopilots = [a for a in args.autopilots.split(",") if a]
    cases = [Case(a, n, s, r) for a in autopilots for n in args.counts
             for s in (args.ardupilot_speedups if a == "ardupilot" else args.px4_speedups)
             for r in range(1, args.runs + 1)]
    before = uptime_line()
    outcomes = []
    with tempfile.TemporaryDirectory(prefix="sitl-speed-") as tmp:
        base = args.keep or Path(tmp)
        for k, case in enumerate(cases, start=1):
            o = measure(case, wall_s=args.wall, warmup_s=args.warmup,
                        first_instance=args.first_instance, base=base)
            outcomes.append(o)
            print(f"{k}/{len(cases)} {row(o)}", file=sys.stderr, flush=True)
    after = uptime_line()
    command = re.sub(r"\s+", " ", command_line("benchmarks.sitl_speed", argv))
    emit(report(outcomes, command, before, after, args.wall), args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
