"""report.md: what the operator reads first."""

from __future__ import annotations


def render_markdown(result, r: dict) -> str:
    m = result.mission
    lines = [f"# Mission report: {r['mission']}", "",
             f"- planner `{r['planner']}`, {len(r['vehicles'])} vehicle(s), time budget "
             f"{m.time_budget_s:g} s, search altitude {r['run']['search_alt_m']:.2f} m",
             f"- **found {r['targets_found']} of {r['targets_total']} targets**; working time "
             f"{r['working_time_s']:.1f} s; total path {r['total_path_length_m']:.1f} m",
             f"- origin (WGS84) {m.origin[0]:.6f}, {m.origin[1]:.6f}, {m.origin[2]:g} m; "
             f"speedup {result.speedup:g}; wall time {result.wall_s:.1f} s"
             + ("; **aborted by the operator**" if result.aborted else ""),
             signing_line(r),
             *([f"- **{r['run']['stream_verdict']}**"] if r["run"].get("stream_verdict")
               else []),
             *(f"- **resumed** from the journal at t = {x['t_s']:.1f} s (the ground service "
               "was restarted; detections before and after are both here)"
               if x["t_s"] is not None else "- **resumed** from the journal before the search"
               for x in r["run"].get("resumed", [])), "",
             "![map](map.png)", "", "## Vehicles", "",
             "| id | autopilot | end | path (m) | finish (s) | found | setpoints | "
             "interval p99 / max (s) | retries | outcome |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    rows = {v["id"]: v for v in r["vehicles"]}
    for v in r["vehicle_runs"]:
        met = rows[v["id"]]
        ln = v["link"]
        land = "landed, disarmed" if v["landed_at_end"] and not v["armed_at_end"] else "**not " \
            "landed/disarmed**"
        if v.get("lost"):
            land = "**lost** (link gone; its failsafe has it)"
        lines.append(f"| {v['id']} | {v['autopilot']} | {land} | {met['path_length_m']:.1f} | "
                     f"{met['finish_time_s']:.1f} | {len(v['detections'])} | "
                     f"{ln['setpoints_sent']} | {_intervals(v.get('setpoints'))} | "
                     f"{ln['command_retries']} | "
                     f"{v['error'] or v['end_reason'] or ''} |")
    lines += ["", "## Detections", "", "| t (s) | vehicle | target | lat | lon |",
              "|---|---|---|---|---|"]
    own = {(v["id"], d["target"]): d for v in r["vehicle_runs"] for d in v["detections"]}
    for f in r["found"]:
        det = own.get((f["vehicle"], f["target"]))
        where = (f"{det['lat_deg']:.7f} | {det['lon_deg']:.7f}" if det is not None
                 else "heard from the peer | (its own report has it)")
        lines.append(f"| {f['t_s']:.1f} | {f['vehicle']} | {f['target']} | {where} |")
    lines += ["", "Files: `report.json` (metrics and link statistics), `map.png`, "
              "`detections.geojson`, `paths.geojson` (WGS84), `vehicleN.tlog` (every MAVLink "
              "message sent and received).", ""]
    return "\n".join(lines)


def _intervals(s: dict | None) -> str:
    """Setpoint interval p99 / max in mission time, bold past the autopilot's tolerance."""
    if not s or s.get("max_s") is None:
        return "-"
    text = f"{s['p99_s']:.2f} / {s['max_s']:.2f}"
    tol = s.get("tolerance_s")
    return f"**{text}**" if tol is not None and s["max_s"] > tol else text


def signing_line(r: dict) -> str:
    """Whether the links were signed (key ids only) and what was refused."""
    runs = [v for v in r["vehicle_runs"] if v["link"].get("signing") is not None]
    if not runs:
        return "- MAVLink signing: off"
    ids = sorted({v["link"]["signing"]["key_id"] for v in runs})
    who = ", ".join(str(v["id"]) for v in runs)
    refused = sum(v["link"]["signing"]["rejected"] for v in runs)
    return (f"- MAVLink signing: on for vehicle(s) {who} (key id {', '.join(ids)}); "
            f"{refused} frame(s) from them refused for a missing or wrong signature")
