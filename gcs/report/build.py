"""report.json: the metrics schema (``gcs.metrics``) plus per-vehicle flight and link data.

Extra top-level fields beside the metrics: ``"run"`` (speedup, wall time, peak RSS of the
process, aborted, the mission origin) and ``"vehicle_runs"``: per vehicle its autopilot,
final phase, error, end reason, whether it was lost (its heartbeat stopped), detections,
``"safety"`` (setpoints the safety envelope corrected or refused, per kind: nonfinite,
fence, altitude, speed, accel, separation) and ``"link"`` statistics (messages in and
out, setpoints sent and their mean rate during the search in mission time, command sends
and retries, camera duplicates and recovered detections, messages dropped for impossible
values, malformed datagrams on its connection, and ``"signing"``: null, or the key id and
the signing verdicts on its frames), and ``"setpoints"``: the intervals between the
setpoints sent to it in mission time (p50, p99, max, gaps over 0.5 s) beside how long its
autopilot flies on without one. ``run.stream_verdict`` is null, or the line saying the
stream did not keep up (:func:`gcs.deadlines.verdict`).
"""

from __future__ import annotations

import json
import math
import resource
from dataclasses import asdict

import numpy as np

from gcs.deadlines import verdict
from gcs.metrics import build_metrics, prior_rank_ideal
from gcs.planner.belief import FoundTargets
from gcs.safety import KINDS


def mission_found(agents) -> FoundTargets:
    """The team's found list: every vehicle's detections in time order, each target once.
    A ``gcs agent`` process flies only some of the team: the targets its vehicles heard
    their peers report over the bus count too (with no path length: not known here)."""
    found = FoundTargets()
    ours = {a.cfg.vehicle_id for a in agents}
    rows = sorted([(d.t_s, a.cfg.vehicle_id, d.key, d.path_length_m)
                   for a in agents for d in a.record.detections]
                  + [(t, vid, key, None) for a in agents
                     for key, (t, vid) in a.record.peer_found.items() if vid not in ours],
                  key=lambda r: r[:3])
    for t, vid, key, path in rows:
        found.record(key, vid, t, path)
    return found


def _end_time(agents, found: FoundTargets, n_targets: int, budget: float) -> float:
    if n_targets and len(found) == n_targets:
        return max(d.t_s for d in found.detections)
    ends = [a.record.samples[-1][0] for a in agents if a.record.samples]
    return min(budget, max(ends)) if ends else 0.0


def link_stats(agent, link, conn) -> dict:
    rec, st, cmd = agent.record, link.stats, link.commands
    duration = (rec.samples[-1][0] - rec.samples[0][0]) if len(rec.samples) > 1 else 0.0
    return {
        "rx_messages": st.rx_messages, "tx_messages": st.tx_messages,
        "setpoints_sent": st.setpoints_sent,
        "search_duration_s": duration,
        "commands_sent": cmd.sent, "command_retries": cmd.retries,
        "acks_unmatched": cmd.acks_unmatched,
        "detector": asdict(link.detector), "components": {
            str(c): _component(t) for c, (t, _) in sorted(link.components.items())},
        "stream_requests": dict(link.stream_results),
        "streams_off": dict(link.streams_off), "rx_rejected": st.rx_rejected,
        "rx_components": st.rx_components,
        "connection": conn.text, "connection_malformed": conn.counters.malformed,
        "connection_datagrams": conn.counters.datagrams,
        "tlog_frames": link.tlog.frames if link.tlog is not None else 0,
        "adapter": agent.ap.stats(),
        "signing": signing_stats(conn, link.sysid),
    }


def _component(mav_type: int) -> str:
    from gcs.link.codec import M

    enum = M.enums["MAV_TYPE"].get(mav_type)
    return enum.name.removeprefix("MAV_TYPE_") if enum is not None else str(mav_type)


def signing_stats(conn, sysid: int) -> dict | None:
    """MAVLink signing on this vehicle's connection (None: off): the key's id (a hash,
    never the key), and what the vehicle sent by verdict (gcs.link.signing)."""
    signer = conn.signer
    if signer is None:
        return None
    c = signer.counters(sysid)
    return {"key_id": signer.key.key_id, "link_id": signer.link_id, "signed_in": c.signed,
            "untrusted": c.untrusted, "unsigned": c.unsigned, "bad_signature": c.bad_signature,
            "replayed": c.replayed, "rejected": c.rejected,
            "connection_signed_out": signer.signed_out, "connection_unsignable": signer.unsignable,
            "timestamp_write_errors": signer.stamps.write_errors}


def build_report(result) -> dict:
    m, scene, agents = result.mission, result.scene, result.agents
    n_targets = len(scene.targets_xy_m)
    found = mission_found(agents)
    end_t = _end_time(agents, found, n_targets, m.time_budget_s)
    steps = [s for a in agents for s in a.searcher.step_s]
    grid = scene.grid
    prior = scene.prior / scene.prior.sum()
    metrics = build_metrics(
        mission=m.name, planner=m.search.planner, seed=m.sim.seed, n_targets=n_targets,
        found=found, end_t_s=end_t, time_budget_s=m.time_budget_s,
        vehicles=[(a.cfg.vehicle_id, a.record.samples or [(0.0, *a_start(m, a))],
                   a.record.idle_since_s) for a in agents],
        step_s=steps,
        ideal=prior_rank_ideal(grid, prior, scene.targets_xy_m, m.search.sensor_side_m))
    conns = {id(c): c for c in result.connections.values()}
    runs = []
    for a in agents:
        link = result.links[a.cfg.vehicle_id]
        conn = conns.get(id(link.conn), link.conn)
        rec = a.record
        runs.append({
            "id": rec.vehicle_id, "autopilot": rec.autopilot, "phase": rec.phase,
            "error": rec.error, "end_reason": rec.end_reason, "lost": rec.lost,
            "link_outages": list(rec.link_outages),
            "peer_stamps_refused": rec.peer_stamps_refused,
            "armed_at_end": link.state.armed, "landed_at_end": link.state.on_ground,
            "detections": [{"target": d.key, "t_s": d.t_s, "x_m": d.x_m, "y_m": d.y_m,
                            "lat_deg": d.lat_deg, "lon_deg": d.lon_deg,
                            "component": d.component}
                           for d in rec.detections],
            "duplicates_dropped": rec.duplicates_dropped,
            "plan_modes": rec.plan_modes,
            # mission time from asking for a plan to flying it
            "plan_latency": _spread(rec.plan_latency_s),
            "stale_plans": rec.stale_plans,
            # setpoints the safety envelope corrected or refused, per kind (gcs.safety)
            "safety": {k: rec.safety.get(k, 0) for k in KINDS},
            "coverage_merged": rec.coverage_merged,
            # the Zenoh bus counts what it received, dropped as malformed or emulated away
            "peer_bus": vars(a.bus.stats).copy() if hasattr(a.bus, "stats") else None,
            "search_end_t_s": rec.samples[-1][0] if rec.samples else None,
            "link": link_stats(a, link, conn),
            "arm_refusals": a.ap.arm_refusals, "notes": list(a.ap.notes),
            "rtl_alt_m": a.cfg.rtl_alt_m,
            # the vehicle's own clock (time_boot_ms) per mission second (gcs.link.timecheck)
            "vehicle_clock_ratio": _clock_ratio(result, rec.vehicle_id),
            # intervals between setpoints sent, mission time (gcs.deadlines)
            "setpoints": setpoint_stats(m, a),
        })
    metrics["run"] = {"speedup": result.speedup, "wall_s": result.wall_s,
                      # this ground process's peak resident memory (Linux: kB -> MB)
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "aborted": result.aborted, "origin": list(m.origin),
                      "search_alt_m": m.run.search_alt_m,
                      "search_start_tlog_s": result.search_start_tlog_s,
                      "sim_exit_codes": {str(k): v for k, v in result.sim_exit_codes.items()},
                      "tasks_left": result.tasks_left, "threads_left": result.threads_left,
                      "resumed": resumed_at(result),
                      "planner_workers": len(getattr(result, "planner_pids", [])),
                      "stream_verdict": verdict(result.speedup,
                                                {r["id"]: r["setpoints"] for r in runs})}
    metrics["vehicle_runs"] = runs
    return metrics


def _spread(x: list[float]) -> dict:
    if not x:
        return {"n": 0, "p50_s": None, "max_s": None}
    return {"n": len(x), "p50_s": float(np.median(x)), "max_s": float(max(x))}


def setpoint_stats(m, agent) -> dict:
    """The agent's setpoint intervals, with how long its autopilot flies on without one
    (the adapter's parameter; under --sim the mission's sim_params value of it)."""
    param, tol_s = agent.ap.setpoint_loss
    for v in m.vehicles:
        if v.id == agent.cfg.vehicle_id and param in (v.sim_params or {}):
            tol_s = float(v.sim_params[param])
    t0 = agent._t0 if agent._t0 is not None else 0.0
    return {**agent.stream_stats.summary(t0), "tolerance_param": param,
            "tolerance_s": tol_s if math.isfinite(tol_s) else None}


def _clock_ratio(result, vid: int) -> float | None:
    check = getattr(result, "vehicle_clocks", {}).get(vid)
    return None if check is None else check.ratio


def resumed_at(result) -> list[dict]:
    """When the ground service was restarted from its journal (gcs run --resume): mission
    clock time and search time (None if the search had not started yet)."""
    t0 = getattr(result, "search_start_clock_s", None)
    return [{"clock_s": c, "t_s": None if t0 is None else c - t0}
            for c in getattr(result, "resumed_clock_s", [])]


def a_start(m, agent) -> tuple[float, float]:
    for v in m.vehicles:
        if v.id == agent.cfg.vehicle_id:
            return v.start_xy_m
    return (0.0, 0.0)


def write_report(result) -> str:
    """Write every report file into ``result.out_dir``; return a short summary."""
    from gcs.report.geojson import write_geojson
    from gcs.report.markdown import render_markdown
    from gcs.report.plot import plot_map

    out = result.out_dir
    report = build_report(result)
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    write_geojson(result, report, out)
    md = render_markdown(result, report)
    (out / "report.md").write_text(md)
    plot_map(result, report, out / "map.png")
    return summary_text(report)


def summary_text(r: dict) -> str:
    ours = {v["id"] for v in r["vehicle_runs"]}
    heard = sum(f["vehicle"] not in ours for f in r["found"])
    by = f" ({heard} of them heard from peers)" if heard else ""
    lines = [f"mission {r['mission']}: found {r['targets_found']}/{r['targets_total']} targets"
             f"{by}, working time {r['working_time_s']:.1f} s, total path "
             f"{r['total_path_length_m']:.1f} m"]
    for v in r["vehicle_runs"]:
        state = "landed, disarmed" if v["landed_at_end"] and not v["armed_at_end"] else (
            "ARMED" if v["armed_at_end"] else "not landed")
        why = v["error"] or v["end_reason"] or ""
        lines.append(f"  vehicle {v['id']} ({v['autopilot']}): {v['phase']}, {state}; {why}")
    if r["run"].get("stream_verdict"):
        lines.append("warning: " + r["run"]["stream_verdict"])
    return "\n".join(lines)
