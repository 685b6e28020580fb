"""Does the vehicle's clock run at the mission clock's pace?

``gcs run --speedup K`` runs the mission clock K times faster than the wall clock,
because the vehicles (vehicle-sim, or SITL started with its own speed-up) do. Every
timeout, setpoint rate and report time follows the mission clock, so a wrong K flies a
wrong mission: setpoints K times too sparse for the vehicle (a failsafe), or timeouts
K times too short. The vehicle's ``time_boot_ms`` is its own simulated time (ArduPilot
SITL: AP_HAL::millis; PX4 SITL in lockstep: hrt_absolute_time), so its rate against the
mission clock should be 1.
"""

from __future__ import annotations

from dataclasses import dataclass

#: how much mission time to watch before judging, and how far off 1 is wrong
MIN_SPAN_S = 20.0
TOLERANCE = 0.25


@dataclass
class ClockRatio:
    """Vehicle seconds per mission second, from (mission clock, time_boot_ms) samples."""

    first: tuple[float, float] | None = None
    ratio: float | None = None
    warned: bool = False

    def update(self, clock_s: float, boot_s: float) -> str | None:
        """Take a sample; returns a warning the first time the ratio is off."""
        if self.first is None or boot_s < self.first[1]:  # first sample, or a reboot
            self.first = (clock_s, boot_s)
            return None
        span = clock_s - self.first[0]
        if span < MIN_SPAN_S:
            return None
        self.ratio = (boot_s - self.first[1]) / span
        if self.warned or abs(self.ratio - 1.0) <= TOLERANCE:
            return None
        self.warned = True
        return (f"its clock runs at {self.ratio:.2f}x the mission clock (time_boot_ms advanced "
                f"{boot_s - self.first[1]:.1f} s in {span:.1f} s of mission time): gcs run "
                "--speedup must be the speed-up the vehicle runs at")
