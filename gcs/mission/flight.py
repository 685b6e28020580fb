"""Mission keys for flying with real MAVLink (``gcs run`` and ``gcs agent``).

```toml
[mission]
origin = [47.397742, 8.545594, 488.0]   # WGS84 lat_deg, lon_deg, alt_m AMSL of the scene
                                        # origin (ENU 0, 0, 0); default: this point

[run]                                   # optional
search_alt_m = 15.0                     # flown at this height above home, 5..120 m; the
                                        # detector's footprint there is search.sensor_side_m
rtl_alt_m = 20.0                        # return altitude of the first vehicle (default:
rtl_alt_step_m = 5.0                    #   search_alt_m + 5); each next one this much higher
relaunch_after_failsafe = false         # take off again a vehicle found landed after a
                                        # link outage (or when resumed); off: it stays down
preflight_timeout_s = 180.0             # wait this long for a GPS fix and a position estimate
arm_timeout_s = 60.0                    # try arming this long while pre-arm checks refuse
setpoint_hz = 15.0                      # setpoint stream rate, >= 10 Hz
belief_epsilon = 1e-4                   # end when less belief than this is left
end_action = "rtl"                      # or "land"
min_battery = 0.3                       # preflight: refuse below this charge fraction
signing_key_file = "fleet.key"          # MAVLink 2 signing key of every vehicle (64 hex
                                        # characters; relative to the mission file)
provision_signing = false               # put the key on each vehicle with SETUP_SIGNING
                                        # before preflight (one vehicle per connection)
snapshot_period_s = 10.0                # journal: belief snapshot every this much mission time
planner_workers = 2                     # planner processes (default: one per vehicle, at
                                        # most one per core); 0: threads, not isolated

[[vehicles]]
autopilot = "px4"                       # "px4" (default), "ardupilot" or "mavsdk"
connection = "udpin:0.0.0.0:14541"      # the GCS side; default with --sim: a free port
sim_params = { COM_OF_LOSS_T = 2.0 }    # vehicle-sim --param values (--sim only)
sim_link_outages = [[60.0, 10.0]]       # vehicle-sim --link-outage START:DURATION (--sim only)
sim_origin_offset_m = [3.0, -2.0, -1.5] # vehicle-sim --origin-offset N,E,D (--sim only)
sim_photo_interval_s = 2.0              # vehicle-sim --photo-interval S (--sim only)
signing_key_file = "v1.key"             # this vehicle's own key, instead of run's
```

A key file is read (and checked) when the mission loads; its content never appears in
an error message. Vehicles sharing one connection must share one key.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.mission._fields import (
    MissionFileError,
    check_keys,
    number_field,
    show,
    string_field,
)

AUTOPILOTS = ("px4", "ardupilot", "mavsdk")
END_ACTIONS = ("rtl", "land")
DEFAULT_ORIGIN = (47.397742, 8.545594, 488.0)
RUN_KEYS = ("search_alt_m", "rtl_alt_m", "rtl_alt_step_m", "relaunch_after_failsafe",
            "preflight_timeout_s", "arm_timeout_s", "setpoint_hz", "belief_epsilon",
            "end_action", "min_battery", "signing_key_file", "provision_signing",
            "snapshot_period_s", "planner_workers")
#: keys of earlier versions, and what replaced them
RETIRED_RUN_KEYS = {
    "camera_fov_deg": "the search altitude is run.search_alt_m and the detector's footprint "
                      "there is search.sensor_side_m; remove run.camera_fov_deg",
    "altitude_margin_m": "the search altitude is run.search_alt_m; remove "
                         "run.altitude_margin_m",
}
#: the search altitude's default and floor (metres above home): low enough for a small
#: detector footprint, high enough above people, shrubs and the GPS altitude error
DEFAULT_SEARCH_ALT_M = 15.0
MIN_SEARCH_ALT_M = 5.0
MAX_SEARCH_ALT_M = 120.0
#: the simulated detector sees this much beyond the footprint on each side (m), so the
#: belief never clears a cell the camera did not see
SIM_FOOTPRINT_MARGIN_M = 0.1


@dataclass(frozen=True, kw_only=True)
class RunSpec:
    search_alt_m: float = DEFAULT_SEARCH_ALT_M
    #: None: search_alt_m + 5
    rtl_alt_m: float | None = None
    rtl_alt_step_m: float = 5.0
    relaunch_after_failsafe: bool = False
    preflight_timeout_s: float = 180.0
    arm_timeout_s: float = 60.0
    setpoint_hz: float = 15.0
    belief_epsilon: float = 1e-4
    end_action: str = "rtl"
    min_battery: float = 0.3
    #: MAVLink 2 signing key of every vehicle without its own (None: no signing)
    signing_key_file: Path | None = None
    #: put each vehicle's key on it with SETUP_SIGNING before preflight
    provision_signing: bool = False
    #: the journal's belief snapshots (gcs.resume): this often, in mission seconds
    snapshot_period_s: float = 10.0
    #: planner worker processes (gcs.planning; None: one per vehicle, at most one per
    #: core); 0 plans on threads of the ground's own process (no isolation)
    planner_workers: int | None = None

    def rtl_alt_for(self, rank: int) -> float:
        """The return altitude of the fleet's ``rank``-th vehicle (0, 1, ... by id): each
        one a step higher, so vehicles returning at once do not share an altitude."""
        base = self.rtl_alt_m if self.rtl_alt_m is not None else self.search_alt_m + 5.0
        return base + rank * self.rtl_alt_step_m

    def sim_fov_deg(self, sensor_side_m: float) -> float:
        """The field of view that gives vehicle-sim's detector the footprint
        ``sensor_side_m`` (plus SIM_FOOTPRINT_MARGIN_M a side) at the search altitude."""
        half = (sensor_side_m / 2.0 + SIM_FOOTPRINT_MARGIN_M) / self.search_alt_m
        return math.degrees(2.0 * math.atan(half))


def parse_origin(path: Path, value: Any) -> tuple[float, float, float]:
    field = "mission.origin"
    ok = (isinstance(value, list) and len(value) == 3
          and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                  for v in value))
    if ok:
        lat, lon, alt = (float(v) for v in value)
        ok = -90 <= lat <= 90 and -180 <= lon <= 180 and -500 <= alt <= 10000
    if not ok:
        raise MissionFileError(path, field, "expected [lat_deg, lon_deg, alt_m] with latitude "
                               "-90..90, longitude -180..180 and altitude -500..10000 m, "
                               f"got {show(value)}")
    return lat, lon, alt


def parse_run(path: Path, table: dict[str, Any]) -> RunSpec:
    for key, why in RETIRED_RUN_KEYS.items():
        if key in table:
            raise MissionFileError(path, f"run.{key}", f"no longer read: {why}")
    check_keys(path, "run", table, RUN_KEYS, {})
    kw: dict[str, Any] = {}
    checks = {
        "search_alt_m": (f"a number of metres above home from {MIN_SEARCH_ALT_M:g} to "
                         f"{MAX_SEARCH_ALT_M:g}",
                         lambda v: MIN_SEARCH_ALT_M <= v <= MAX_SEARCH_ALT_M),
        "rtl_alt_m": (f"a number of metres above home from {MIN_SEARCH_ALT_M:g} to "
                      f"{MAX_SEARCH_ALT_M:g}",
                      lambda v: MIN_SEARCH_ALT_M <= v <= MAX_SEARCH_ALT_M),
        "rtl_alt_step_m": ("a number of metres from 0 to 20", lambda v: 0 <= v <= 20),
        "preflight_timeout_s": ("a number of seconds from 10 to 3600",
                                lambda v: 10 <= v <= 3600),
        "arm_timeout_s": ("a number of seconds from 5 to 600", lambda v: 5 <= v <= 600),
        "setpoint_hz": ("a number of Hz from 10 to 50", lambda v: 10 <= v <= 50),
        "belief_epsilon": ("a number in [0, 1)", lambda v: 0 <= v < 1),
        "min_battery": ("a charge fraction in [0, 1]", lambda v: 0 <= v <= 1),
        "snapshot_period_s": ("a number of seconds in [0.5, 3600]",
                              lambda v: 0.5 <= v <= 3600),
    }
    for key, (expected, ok) in checks.items():
        if key in table:
            kw[key] = number_field(path, f"run.{key}", table[key], expected, ok)
    if "planner_workers" in table:
        v = table["planner_workers"]
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 256:
            raise MissionFileError(path, "run.planner_workers",
                                   f"expected a whole number of processes from 0 to 256, "
                                   f"got {show(v)}")
        kw["planner_workers"] = v
    for key in ("relaunch_after_failsafe", "provision_signing"):
        if key in table:
            v = table[key]
            if not isinstance(v, bool):
                raise MissionFileError(path, f"run.{key}", f"expected true or false, got {show(v)}")
            kw[key] = v
    if "end_action" in table:
        v = table["end_action"]
        if v not in END_ACTIONS:
            raise MissionFileError(path, "run.end_action",
                                   f"expected one of {', '.join(END_ACTIONS)}, got {show(v)}")
        kw["end_action"] = v
    if "signing_key_file" in table:
        kw["signing_key_file"] = key_file_field(path, "run.signing_key_file",
                                                table["signing_key_file"])
    return RunSpec(**kw)


def key_file_field(path: Path, field: str, value: Any) -> Path:
    """A signing key file, relative to the mission's folder, read and checked now."""
    from gcs.link.signing import SigningKeyError, load_key

    name = string_field(path, field, value, "a key file name (a string)")
    key_path = path.parent / name
    try:
        load_key(key_path)
    except SigningKeyError as e:
        raise MissionFileError(path, field, str(e)) from None
    return key_path


def vehicle_key_file(run: RunSpec, vehicle: Any) -> Path | None:
    """The signing key file a vehicle flies with: its own, else the mission's."""
    return vehicle.signing_key_file or run.signing_key_file


def check_shared_keys(path: Path, run: RunSpec, vehicles: Sequence[Any]) -> None:
    """Vehicles on one connection share one signer, so they must share one key; keys are
    provisioned one vehicle per connection, and only where every vehicle has one."""
    first: dict[str, tuple[int, Path | None]] = {}
    for k, v in enumerate(vehicles):
        if run.provision_signing and vehicle_key_file(run, v) is None:
            raise MissionFileError(path, "run.provision_signing",
                                   f"expected a signing key for every vehicle, but vehicles[{k}]"
                                   " has none (set run.signing_key_file or its own)")
        if v.connection is None:
            continue
        if run.provision_signing and v.connection in first:
            raise MissionFileError(path, f"vehicles[{k}].connection", (
                f"shared with vehicles[{first[v.connection][0]}]: run.provision_signing puts "
                "a key on one vehicle per connection; provision shared links one vehicle at "
                "a time with gcs signing provision"))
        key = vehicle_key_file(run, v)
        j, other = first.setdefault(v.connection, (k, key))
        if j != k and (None if other is None else other.resolve()) != (
                None if key is None else key.resolve()):
            raise MissionFileError(path, f"vehicles[{k}].signing_key_file",
                                   f"expected the key of vehicles[{j}], which shares its "
                                   f"connection {v.connection!r}")


def parse_vehicle_flight(path: Path, prefix: str, table: dict[str, Any]) -> dict[str, Any]:
    """``autopilot``, ``connection`` and ``sim_params`` of one [[vehicles]] table."""
    out: dict[str, Any] = {"autopilot": "px4", "connection": None, "sim_params": {},
                           "signing_key_file": None, "sim_link_outages": (),
                           "sim_origin_offset_m": (0.0, 0.0, 0.0), "sim_photo_interval_s": None}
    if "autopilot" in table:
        v = table["autopilot"]
        if v not in AUTOPILOTS:
            raise MissionFileError(path, f"{prefix}.autopilot",
                                   f"expected one of {', '.join(AUTOPILOTS)}, got {show(v)}")
        out["autopilot"] = v
    if "connection" in table:
        text = string_field(path, f"{prefix}.connection", table["connection"],
                            "a connection string such as udpin:0.0.0.0:14541")
        from gcs.link.transport import ConnectionStringError, parse_connection

        try:
            parse_connection(text)
        except ConnectionStringError as e:
            raise MissionFileError(path, f"{prefix}.connection", str(e)) from None
        out["connection"] = text
    if "sim_params" in table:
        params = table["sim_params"]
        good = isinstance(params, dict) and all(
            isinstance(k, str) and k and isinstance(v, int | float) and not isinstance(v, bool)
            and math.isfinite(v) for k, v in params.items())
        if not good:
            raise MissionFileError(path, f"{prefix}.sim_params",
                                   f"expected a table of NAME = number, got {show(params)}")
        out["sim_params"] = {k: float(v) for k, v in params.items()}
    if "signing_key_file" in table:
        out["signing_key_file"] = key_file_field(path, f"{prefix}.signing_key_file",
                                                 table["signing_key_file"])
    if "sim_link_outages" in table:
        spans = table["sim_link_outages"]

        def number(x) -> bool:
            return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)

        good = isinstance(spans, list) and all(
            isinstance(sp, list) and len(sp) == 2 and all(map(number, sp)) and sp[0] >= 0
            and sp[1] > 0 for sp in spans)
        if not good:
            raise MissionFileError(path, f"{prefix}.sim_link_outages",
                                   "expected a list of [start_s, duration_s] (start >= 0, "
                                   f"duration > 0), got {show(spans)}")
        out["sim_link_outages"] = tuple((float(a), float(d)) for a, d in spans)
    if "sim_origin_offset_m" in table:
        v = table["sim_origin_offset_m"]
        if not (isinstance(v, list) and len(v) == 3 and all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                and abs(x) <= 10000 for x in v)):
            raise MissionFileError(path, f"{prefix}.sim_origin_offset_m",
                                   f"expected [north_m, east_m, down_m] within 10 km, got "
                                   f"{show(v)}")
        out["sim_origin_offset_m"] = tuple(float(x) for x in v)
    if "sim_photo_interval_s" in table:
        out["sim_photo_interval_s"] = number_field(
            path, f"{prefix}.sim_photo_interval_s", table["sim_photo_interval_s"],
            "a number of seconds from 0.1 to 3600", lambda x: 0.1 <= x <= 3600)
    return out
