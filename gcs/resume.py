"""``gcs run --resume DIR``: what a restarted ground service takes from the journal.

:func:`load_resume` reads ``DIR/journal.jsonl`` (:mod:`gcs.journal`, written by
:mod:`gcs.recorder`) into a :class:`ResumePlan`: the mission (its original file if
unchanged, else the copy ``DIR/mission.toml``), the clock origin and speedup (so mission
time continues), each vehicle's ground connection with the port it had bound (the
vehicle-sim processes keep sending there), their PIDs, the search start, every
detection, the last belief snapshot and the path samples. :func:`restore_agent` puts
them into a new agent before it flies: belief (exactly the snapshot), found targets
and detections (every one journaled, even after the snapshot, with its original time),
the objects already detected, path samples and length.

The simulators of a resumed ``--sim`` mission are not children of the resumed process:
they are checked (``/proc``: alive, a ``vehicle_sim`` of that sysid, so a reused PID
is never signalled) and stopped by PID at the end (:func:`stop_pids`).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import select
import signal
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from gcs.journal import JOURNAL_NAME, JournalError, JournalRead, decode_array, read_journal
from gcs.mission import Mission, Scene, load_mission, load_mission_scene
from gcs.track import Track


class ResumeError(JournalError):
    """A mission that cannot be resumed; the text says why."""


@dataclass
class ResumePlan:
    out_dir: Path
    read: JournalRead
    mission: Mission
    fleet_mission: Mission | None
    scene: Scene
    speedup: float
    sim: bool
    origin_unix_s: float
    #: clock time of the common search start (None: the ground died before it)
    t0_clock_s: float | None
    connections: dict[int, str]
    sim_pids: dict[int, int]
    detections: dict[int, list[dict[str, Any]]] = field(default_factory=dict)
    snapshot: dict[str, Any] | None = None
    states: dict[int, list[dict[str, Any]]] = field(default_factory=dict)
    #: clock times of earlier resumes (this one is journaled when it starts)
    resumes_clock_s: list[float] = field(default_factory=list)
    #: vehicles the journal shows armed, airborne or sent a takeoff: taking one of them
    #: off again is a relaunch (run.relaunch_after_failsafe, or --relaunch)
    launched: set[int] = field(default_factory=set)

    @property
    def journal_path(self) -> Path:
        return self.read.path


def load_resume(out_dir: Path, warn: Callable[[str], None] = lambda _: None) -> ResumePlan:
    """The plan to resume the mission journaled in ``out_dir``; JournalError (one line)
    when there is nothing to resume. ``warn`` hears about a torn last record."""
    read = read_journal(out_dir / JOURNAL_NAME)
    for warning in read.warnings:
        warn(warning)
    path = read.path
    starts = read.of_kind("start")
    if not starts:
        raise ResumeError(f"{path}: no start record: nothing to resume")
    if read.of_kind("end"):
        raise ResumeError(f"{path}: mission already ended (the journal has an end record)")
    start = starts[0]
    if start.get("v") != 1:
        raise ResumeError(f"{path}: journal format {start.get('v')!r}; expected 1")
    mission = _mission(out_dir, start)
    ids = [int(v) for v in start["vehicles"]]
    fleet = None
    if sorted(ids) != sorted(v.id for v in mission.vehicles):
        fleet = mission
        mission = replace(mission, vehicles=tuple(v for v in mission.vehicles if v.id in ids))
    searches = read.of_kind("search")
    plan = ResumePlan(
        out_dir=out_dir, read=read, mission=mission, fleet_mission=fleet,
        scene=load_mission_scene(mission), speedup=float(start["speedup"]),
        sim=bool(start["sim"]), origin_unix_s=float(start["origin_unix_s"]),
        t0_clock_s=float(searches[-1]["t0_clock_s"]) if searches else None,
        connections={int(k): v for k, v in start["connections"].items()},
        sim_pids={int(k): int(v) for k, v in start["sim_pids"].items()},
        resumes_clock_s=[float(r["clock_s"]) for r in read.of_kind("resume")])
    for r in read.records:
        if r["kind"] == "detection":
            plan.detections.setdefault(int(r["vehicle"]), []).append(r)
        elif r["kind"] == "state":
            plan.states.setdefault(int(r["vehicle"]), []).append(r)
            if r.get("armed") or r.get("landed") is False:
                plan.launched.add(int(r["vehicle"]))
        elif r["kind"] == "command" and r.get("name") == "MAV_CMD_NAV_TAKEOFF":
            plan.launched.add(int(r["vehicle"]))
        elif r["kind"] == "snapshot" and (plan.snapshot is None
                                          or r["clock_s"] >= plan.snapshot["clock_s"]):
            plan.snapshot = r
    return plan


def _mission(out_dir: Path, start: dict[str, Any]) -> Mission:
    """The original mission file if it is still there unchanged (its relative scene and
    config paths then still resolve), else the journal's copy."""
    original = Path(start["mission_path"])
    with contextlib.suppress(OSError):
        if hashlib.sha256(original.read_bytes()).hexdigest() == start["mission_sha256"]:
            return load_mission(original)
    copy = out_dir / "mission.toml"
    if not copy.exists():
        raise ResumeError(f"{copy}: missing (and {original} changed or is gone)")
    return load_mission(copy)


def restore_agent(agent, link, plan: ResumePlan) -> None:
    """Put the journal's state of this agent's vehicle into a new, not yet flying agent."""
    from gcs.agent import OwnDetection

    vid, rec = agent.cfg.vehicle_id, agent.record
    agent.has_flown = vid in plan.launched
    snap = plan.snapshot
    if snap is not None and str(vid) in snap["vehicles"]:
        v = snap["vehicles"][str(vid)]
        agent.searcher.belief.restore(decode_array(v["values"]), decode_array(v["observed"]))
    for d in plan.detections.get(vid, []):
        rec.detections.append(OwnDetection(
            key=int(d["target"]), t_s=float(d["t_s"]), path_length_m=float(d["path_length_m"]),
            x_m=float(d["x_m"]), y_m=float(d["y_m"]), lat_deg=float(d["lat_deg"]),
            lon_deg=float(d["lon_deg"]), component=int(d["component"])))
        agent.found_xy[int(d["target"])] = (float(d["x_m"]), float(d["y_m"]))
    rec.team_found.update(int(d["target"]) for ds in plan.detections.values() for d in ds)
    ours = {v.id for v in plan.mission.vehicles}
    for key, t_s, by in (snap or {}).get("found", []):
        rec.team_found.add(int(key))
        if by is not None and int(by) not in ours and t_s is not None:
            rec.peer_found.setdefault(int(key), (float(t_s), int(by)))
    states = plan.states.get(vid, [])
    rec.samples = Track(s for st in states for s in st["samples"])
    rec.wgs84_path = Track(w for st in states for w in st["wgs84"])
    rec.path_m = float(states[-1]["path_m"]) if states else 0.0
    agent.resuming = True


# ----- the simulators, by PID ---------------------------------------------------------
def sim_alive(pid: int, sysid: int) -> bool:
    """Is ``pid`` a running (not zombie) vehicle_sim process flying ``sysid``?"""
    proc = Path(f"/proc/{pid}")
    if not Path("/proc/self").exists():  # no procfs: trust the PID
        try:
            os.kill(pid, 0)
        except OSError:
            return False
        return True
    try:
        args = (proc / "cmdline").read_bytes().split(b"\0")
        state = (proc / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    if state in ("Z", "X") or b"vehicle_sim" not in b" ".join(args):
        return False
    return any(a == b"--sysid" and b == str(sysid).encode() for a, b in zip(args, args[1:],
                                                                                  strict=False))


def stop_pids(pids: dict[int, int], timeout_s: float = 5.0) -> dict[int, str]:
    """SIGTERM each vehicle-sim (sysid -> pid) still running, SIGKILL after ``timeout_s``
    (waiting on a pidfd: no polling). Returns how each ended."""
    out: dict[int, str] = {}
    fds: dict[int, int] = {}
    for sysid, pid in pids.items():
        if not sim_alive(pid, sysid):
            out[sysid] = "not running"
            continue
        with contextlib.suppress(OSError, AttributeError):
            fds[sysid] = os.pidfd_open(pid)
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGTERM)
        out[sysid] = "stopped"
    for sysid, fd in fds.items():
        try:
            ready, _, _ = select.select([fd], [], [], timeout_s)
            if not ready and sim_alive(pids[sysid], sysid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pids[sysid], signal.SIGKILL)
                out[sysid] = "killed"
        finally:
            os.close(fd)
    return out
