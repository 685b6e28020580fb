"""Autopilot behaviour profiles: what PX4 and ArduPilot do where the ground service relies on it."""

from __future__ import annotations

from vehicle_sim.profiles.ardupilot import ArduPilotAutopilot
from vehicle_sim.profiles.base import Action, Autopilot, LandedState, Mode, RawTarget
from vehicle_sim.profiles.px4 import Px4Autopilot

PROFILES: dict[str, type[Autopilot]] = {"px4": Px4Autopilot, "ardupilot": ArduPilotAutopilot}

__all__ = ["PROFILES", "Action", "ArduPilotAutopilot", "Autopilot", "LandedState", "Mode",
           "Px4Autopilot", "RawTarget"]
