"""Fixtures that start real autopilot firmware (SITL) through :mod:`gcs.sitl`.

Tests that need the binaries are marked ``sitl``. When the binaries are missing they
are skipped with a message saying where to get them, except on CI (``CI=true``), where
a missing binary fails the test. The instances use SITL instance numbers from
``$GCS_SITL_INSTANCE`` (default 6) upwards, so they stay clear of instances 0..5.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from sitl_helpers import FIRST_INSTANCE, require_sitl

from gcs.sitl import SitlFleet


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "sitl: starts real ArduCopter / PX4 SITL firmware "
                                       "(gcs.sitl; binaries from $GCS_SITL_DIR)")


StartFleet = Callable[..., SitlFleet]


@pytest.fixture
def start_fleet(tmp_path: Path) -> Iterator[StartFleet]:
    """``start_fleet(autopilot, count=1, **SitlFleet kwargs)``: a started fleet in
    ``tmp_path``, from instance ``FIRST_INSTANCE``; every fleet is stopped at teardown."""
    fleets: list[SitlFleet] = []

    def start(autopilot: str, count: int | None = None, **kw) -> SitlFleet:
        require_sitl(autopilot)
        kw.setdefault("first_instance", FIRST_INSTANCE)
        kw.setdefault("base_dir", tmp_path / f"sitl-{len(fleets)}")
        fleet = SitlFleet(autopilot, count, **kw)
        fleets.append(fleet)
        return fleet.start()

    yield start
    for fleet in fleets:
        fleet.stop()


@pytest.fixture
def start_mission_fleet(tmp_path: Path) -> Iterator[Callable[..., SitlFleet]]:
    """``start_mission_fleet(mission, autopilot, **kw)``: :meth:`SitlFleet.for_mission`
    started, stopped at teardown."""
    fleets: list[SitlFleet] = []

    def start(mission, autopilot: str, **kw) -> SitlFleet:
        require_sitl(autopilot)
        kw.setdefault("first_instance", FIRST_INSTANCE)
        kw.setdefault("base_dir", tmp_path / f"sitl-{len(fleets)}")
        fleet = SitlFleet.for_mission(mission, autopilot=autopilot, **kw)
        fleets.append(fleet)
        return fleet.start()

    yield start
    for fleet in fleets:
        fleet.stop()
