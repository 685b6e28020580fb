"""The peer payload format, version 1: UTF-8 JSON objects, one per Zenoh sample.

Every payload has ``"v": 1`` and a ``"type"``:

- ``"state"`` on ``<prefix>/<mission>/vehicles/<id>/state``::

    {"v": 1, "type": "state", "id": 2, "t_s": 12.4, "seq": 62,
     "p_xy_m": [x, y], "v_xy_mps": [vx, vy], "goal_xy_m": [x, y] or null}

  Positions are scene ENU metres (x east, y north from the map's lower-left corner),
  ``t_s`` is mission time (seconds since the common search start).
- ``"found"`` on ``.../vehicles/<id>/found``: ``{"v": 1, "type": "found", "vehicle": 2,
  "key": 7, "t_s": 30.2, "x_m": .., "y_m": ..}``.
- ``"coverage"`` on ``.../vehicles/<id>/coverage``: ``{"v": 1, "type": "coverage",
  "vehicle", "seq", "t_s", "snapshot": bool, "cells": B64, "values": B64,
  "found": [[key, vehicle, t_s], ...]}`` where ``cells`` is zlib-compressed little-endian
  uint32 flat cell indices (row-major, row 0 = southern edge) and ``values`` the matching
  zlib-compressed little-endian float64 remaining belief (prior normalised to sum 1).

Readers refuse other versions. :func:`decode` raises :class:`PayloadError` on anything
malformed; the bus drops and counts such payloads. Malformed includes hostile numbers a
well-formed writer never sends: positions beyond ``MAX_POS_M`` or speeds beyond
``MAX_VEL_MPS``; coverage cells that are not strictly ascending or (given the grid's
``n_cells``) outside the grid; remaining belief outside [0, 1] (the prior sums to 1);
and arrays that decompress to more than ``n_cells`` (else ``MAX_ITEMS``) items.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import zlib
from typing import Any

import numpy as np

from gcs.peers.crdt import CoverageSummary, Detected
from gcs.peers.memory import TargetReport
from gcs.searcher import PeerState

VERSION = 1
Message = PeerState | TargetReport | CoverageSummary
MAX_POS_M = 1e6
MAX_VEL_MPS = 1e3
#: the most items an array may hold when the grid's size is not known (a zlib bomb of a
#: few kilobytes must not become gigabytes)
MAX_ITEMS = 1 << 24


class PayloadError(ValueError):
    """A payload that is not a valid version-1 peer message."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def topic(msg: Message) -> str:
    """The last key segment a message is published under."""
    if isinstance(msg, PeerState):
        return "state"
    return "found" if isinstance(msg, TargetReport) else "coverage"


def sender(msg: Message) -> int:
    return msg.id if isinstance(msg, PeerState) else msg.vehicle


def _xy(a) -> list[float]:
    return [float(a[0]), float(a[1])]


def _pack(a: np.ndarray, dtype: str) -> str:
    return base64.b64encode(zlib.compress(np.asarray(a, dtype=dtype).tobytes(), 1)).decode()


def encode(msg: Message) -> bytes:
    if isinstance(msg, PeerState):
        obj: dict[str, Any] = {
            "v": VERSION, "type": "state", "id": msg.id, "t_s": msg.t_s, "seq": msg.seq,
            "p_xy_m": _xy(msg.p_xy_m), "v_xy_mps": _xy(msg.v_xy_mps),
            "goal_xy_m": None if msg.goal_xy_m is None else _xy(msg.goal_xy_m)}
    elif isinstance(msg, TargetReport):
        obj = {"v": VERSION, "type": "found", "vehicle": msg.vehicle, "key": msg.key,
               "t_s": msg.t_s, "x_m": msg.x_m, "y_m": msg.y_m}
    else:
        obj = {"v": VERSION, "type": "coverage", "vehicle": msg.vehicle, "seq": msg.seq,
               "t_s": msg.t_s, "snapshot": msg.snapshot, "cells": _pack(msg.cells, "<u4"),
               "values": _pack(msg.values, "<f8"),
               "found": [[d.key, d.vehicle, d.t_s] for d in msg.found]}
    return json.dumps(obj, separators=(",", ":")).encode()


def _num(obj: dict, key: str, limit: float = math.inf) -> float:
    v = obj.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
            or not abs(v) <= limit:
        what = "a finite number" if limit == math.inf else f"a number within +-{limit:g}"
        raise PayloadError(f"{key}: expected {what}, got {v!r}"[:120])
    return float(v)


def _int(obj: dict, key: str, lo: int = 0) -> int:
    v = obj.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise PayloadError(f"{key}: expected an integer >= {lo}, got {v!r}"[:120])
    return v


def _point(obj: dict, key: str, limit: float, optional: bool = False) -> np.ndarray | None:
    v = obj.get(key)
    if v is None and optional:
        return None
    ok = isinstance(v, list) and len(v) == 2 and all(
        isinstance(c, int | float) and not isinstance(c, bool) and math.isfinite(c)
        and abs(c) <= limit for c in v)
    if not ok:
        raise PayloadError(f"{key}: expected [x, y], two finite numbers within +-{limit:g}, "
                           f"got {v!r}"[:120])
    return np.array(v, dtype=np.float64)


def _unpack(obj: dict, key: str, dtype: str, max_items: int) -> np.ndarray:
    v = obj.get(key)
    if not isinstance(v, str):
        raise PayloadError(f"{key}: expected base64 text")
    size = np.dtype(dtype).itemsize
    d = zlib.decompressobj()
    try:
        raw = d.decompress(base64.b64decode(v, validate=True), max_items * size + 1)
    except (binascii.Error, zlib.error, ValueError) as e:
        raise PayloadError(f"{key}: {e}") from None
    if len(raw) > max_items * size:
        raise PayloadError(f"{key}: more than {max_items} items")
    if not d.eof:
        raise PayloadError(f"{key}: incomplete or truncated zlib stream")
    if len(raw) % size:
        raise PayloadError(f"{key}: {len(raw)} bytes is not a whole number of items")
    return np.frombuffer(raw, dtype=dtype)


def _coverage(obj: dict, n_cells: int | None) -> CoverageSummary:
    max_items = MAX_ITEMS if n_cells is None else n_cells
    cells = _unpack(obj, "cells", "<u4", max_items).astype(np.int64)
    values = _unpack(obj, "values", "<f8", max_items).astype(np.float64)
    if len(cells) != len(values):
        raise PayloadError(f"{len(cells)} cells but {len(values)} values")
    if n_cells is not None and len(cells) and int(cells.max()) >= n_cells:
        raise PayloadError(f"cell index {int(cells.max())} outside the grid ({n_cells} cells)")
    if (np.diff(cells) <= 0).any():
        raise PayloadError("cells: expected strictly ascending indices")
    if not np.isfinite(values).all() or (values < 0).any() or (values > 1).any():
        raise PayloadError("values: expected remaining belief, finite numbers in [0, 1]")
    found_raw = obj.get("found")
    if not isinstance(found_raw, list):
        raise PayloadError("found: expected a list")
    found = []
    for f in found_raw:
        if not isinstance(f, list) or len(f) != 3:
            raise PayloadError("found: expected [key, vehicle, t_s] items")
        d = {"key": f[0], "vehicle": f[1], "t_s": f[2]}
        found.append(Detected(key=_int(d, "key", lo=-(2**62)), vehicle=_int(d, "vehicle"),
                              t_s=_num(d, "t_s")))
    if not isinstance(obj.get("snapshot"), bool):
        raise PayloadError("snapshot: expected true or false")
    return CoverageSummary(vehicle=_int(obj, "vehicle"), seq=_int(obj, "seq"),
                           t_s=_num(obj, "t_s"), snapshot=obj["snapshot"], cells=cells,
                           values=values, found=tuple(found))


def decode(data: bytes, *, n_cells: int | None = None) -> Message:
    """A message from a payload; PayloadError if it is not a valid version-1 message."""
    try:
        obj = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise PayloadError(f"not JSON: {e}"[:120]) from None
    if not isinstance(obj, dict):
        raise PayloadError("expected a JSON object")
    v = obj.get("v")
    if isinstance(v, bool) or not isinstance(v, int) or v != VERSION:  # true == 1 in Python
        raise PayloadError(f"unsupported payload version {obj.get('v')!r}"[:120])
    kind = obj.get("type")
    if kind == "state":
        return PeerState(id=_int(obj, "id"), t_s=_num(obj, "t_s"), seq=_int(obj, "seq"),
                         p_xy_m=_point(obj, "p_xy_m", MAX_POS_M),
                         v_xy_mps=_point(obj, "v_xy_mps", MAX_VEL_MPS),
                         goal_xy_m=_point(obj, "goal_xy_m", MAX_POS_M, optional=True))
    if kind == "found":
        return TargetReport(vehicle=_int(obj, "vehicle"), key=_int(obj, "key", lo=-(2**62)),
                            t_s=_num(obj, "t_s"), x_m=_num(obj, "x_m", MAX_POS_M),
                            y_m=_num(obj, "y_m", MAX_POS_M))
    if kind == "coverage":
        return _coverage(obj, n_cells)
    raise PayloadError(f"unknown type {kind!r}"[:120])
