"""A battery that drains with time and speed.

Current draw: ``idle_a`` while armed on the ground, ``hover_a`` in the air, plus
``speed_a_per_mps2 * speed^2`` (more power in forward flight and climbs), all times
``drain_scale`` (the ``VSIM_BAT_DRAIN`` parameter, to make battery tests short). Voltage
falls linearly with the charge used, from ``cells * 4.2`` V full to ``cells * 3.5`` V empty.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class BatterySpec:
    capacity_mah: float = 5000.0
    cells: int = 4
    idle_a: float = 0.8
    hover_a: float = 15.0
    speed_a_per_mps2: float = 0.15


class Battery:
    def __init__(self, spec: BatterySpec = BatterySpec()) -> None:
        self.spec = spec
        self.used_mah = 0.0
        self.current_a = 0.0
        self.drain_scale = 1.0

    def step(self, dt_s: float, *, armed: bool, airborne: bool, speed_mps: float) -> None:
        s = self.spec
        if not armed:
            amps = 0.0
        elif airborne:
            amps = s.hover_a + s.speed_a_per_mps2 * speed_mps * speed_mps
        else:
            amps = s.idle_a
        self.current_a = amps * self.drain_scale
        self.used_mah = min(s.capacity_mah, self.used_mah + self.current_a * dt_s / 3.6)

    @property
    def remaining(self) -> float:
        """Fraction of the charge left, in [0, 1]."""
        return max(0.0, 1.0 - self.used_mah / self.spec.capacity_mah)

    @property
    def remaining_mah(self) -> float:
        return self.spec.capacity_mah - self.used_mah

    @property
    def voltage_v(self) -> float:
        return self.spec.cells * (3.5 + 0.7 * self.remaining)

    def time_remaining_s(self) -> float:
        if self.current_a <= 0:
            return 0.0
        return self.remaining_mah * 3.6 / self.current_a
