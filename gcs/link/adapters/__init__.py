"""Autopilot adapters behind one small interface (:class:`Autopilot` in ``base``)."""

from gcs.link.adapters.base import AdapterError, Autopilot, PreflightError

ADAPTER_NAMES = ("px4", "ardupilot", "mavsdk")


def make_adapter(name: str, link, **kw) -> Autopilot:
    """The adapter for ``autopilot = name`` in a mission file."""
    if name == "px4":
        from gcs.link.adapters.px4 import Px4Adapter

        return Px4Adapter(link, **kw)
    if name == "ardupilot":
        from gcs.link.adapters.ardupilot import ArduPilotAdapter

        return ArduPilotAdapter(link, **kw)
    if name == "mavsdk":
        from gcs.link.adapters.mavsdk import MavsdkAdapter

        return MavsdkAdapter(link, **kw)
    raise ValueError(f"expected one of {', '.join(ADAPTER_NAMES)}, got {name!r}")


__all__ = ["ADAPTER_NAMES", "AdapterError", "Autopilot", "PreflightError", "make_adapter"]
