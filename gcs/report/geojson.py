"""detections.geojson and paths.geojson (RFC 7946: WGS84 [lon, lat, alt] positions)."""

from __future__ import annotations

import json
from pathlib import Path

from gcs.geo import GeoOrigin


def _geo(result) -> GeoOrigin:
    lat, lon, alt = result.mission.origin
    return GeoOrigin(lat_deg=lat, lon_deg=lon, alt_m=alt)


def paths_collection(result) -> dict:
    geo = _geo(result)
    feats = []
    for a in result.agents:
        coords = []
        for _, x, y in a.record.samples[::5] + a.record.samples[-1:]:
            lat, lon, _ = geo.enu_to_wgs84(x, y, 0.0)
            coords.append([round(lon, 8), round(lat, 8)])
        if len(coords) < 2:
            continue
        feats.append({"type": "Feature",
                      "geometry": {"type": "LineString", "coordinates": coords},
                      "properties": {"vehicle": a.cfg.vehicle_id, "autopilot": a.ap.name,
                                     "path_length_m": round(a.record.path_m, 2)}})
    return {"type": "FeatureCollection", "features": feats}


def detections_collection(result, report: dict) -> dict:
    feats = []
    for v in report["vehicle_runs"]:
        for d in v["detections"]:
            feats.append({"type": "Feature",
                          "geometry": {"type": "Point",
                                       "coordinates": [round(d["lon_deg"], 8),
                                                       round(d["lat_deg"], 8)]},
                          "properties": {"vehicle": v["id"], "target": d["target"],
                                         "t_s": round(d["t_s"], 2), "component": d["component"]}})
    return {"type": "FeatureCollection", "features": feats}


def write_geojson(result, report: dict, out: Path) -> None:
    (out / "paths.geojson").write_text(json.dumps(paths_collection(result)) + "\n")
    (out / "detections.geojson").write_text(
        json.dumps(detections_collection(result, report)) + "\n")
