"""A small, real parameter set: definitions with ranges, values, and their wire encoding.

Integer parameters travel as MAV_PARAM_TYPE_INT32. PX4 packs an integer's bytes into the
float field of PARAM_VALUE/PARAM_SET ("bytewise"); ArduPilot sends the integer's value as
a float ("C cast"). Each profile says which it uses, as AUTOPILOT_VERSION advertises.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True, kw_only=True)
class ParamDef:
    name: str
    default: float
    min: float
    max: float
    is_int: bool = False
    doc: str = ""

    def __post_init__(self) -> None:
        if len(self.name) > 16:
            raise ValueError(f"parameter name longer than 16 characters: {self.name}")


class ParamStore:
    """Parameter values by name, in definition order (the PARAM_VALUE index)."""

    def __init__(self, defs: list[ParamDef], *, bytewise: bool) -> None:
        self.defs = {d.name: d for d in defs}
        self.names = [d.name for d in defs]
        self.values = {d.name: float(d.default) for d in defs}
        self.bytewise = bytewise

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def get_int(self, name: str) -> int:
        return int(self.values[name])

    def set(self, name: str, value: float) -> bool:
        """Set a value if the name exists and the value is in range (integers: whole)."""
        d = self.defs.get(name)
        if d is None or not math.isfinite(value) or not d.min <= value <= d.max:
            return False
        if d.is_int and value != int(value):
            return False
        self.values[name] = float(int(value)) if d.is_int else float(value)
        return True

    def index(self, name: str) -> int:
        return self.names.index(name)

    def wire_type(self, name: str) -> int:
        return MAV_PARAM_TYPE_INT32 if self.defs[name].is_int else MAV_PARAM_TYPE_REAL32

    def encode(self, name: str) -> float:
        """The float to put in PARAM_VALUE.param_value."""
        v = self.values[name]
        if self.defs[name].is_int and self.bytewise:
            return struct.unpack("<f", struct.pack("<i", int(v)))[0]
        return v

    def decode(self, name: str, wire_value: float, wire_type: int) -> float:
        """The value a PARAM_SET carries, given its declared type."""
        if wire_type in (1, 2, 3, 4, 5, 6) and self.bytewise:
            raw = struct.pack("<f", wire_value)
            fmt = {1: "<B3x", 2: "<b3x", 3: "<H2x", 4: "<h2x", 5: "<I", 6: "<i"}[wire_type]
            return float(struct.unpack(fmt, raw)[0])
        return float(wire_value)
