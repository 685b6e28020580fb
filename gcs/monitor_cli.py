"""``gcs monitor``: argument checks and the wiring of gcs.peers.monitor."""

from __future__ import annotations

import argparse
import asyncio

from gcs.mission import GeneratorParamError, SceneFileError, load_mission, load_mission_scene


class MonitorUsageError(Exception):
    """A bad flag or an unusable Zenoh setup for ``gcs monitor``; the text says which."""


def endpoints_for(zenoh_spec, connect: tuple[str, ...], mode: str | None):
    """(mode, listen, connect) for the monitor's session. ``--connect`` wins; else the
    mission's ``[zenoh]``: its connect endpoints (as a client when the mission says
    router), or, when it only listens, a client of those listen endpoints."""
    if connect:
        return mode or "client", (), connect
    z = zenoh_spec
    if z.connect:
        return (mode or ("client" if z.mode == "router" else z.mode)), (), z.connect
    if z.listen:
        return mode or "client", (), z.listen
    if z.config_file is not None:
        return mode or z.mode, (), ()
    raise MonitorUsageError("the mission's [zenoh] has no endpoints (its agents listen on "
                            "random loopback ports); pass --connect ENDPOINT")


def monitor_command(args: argparse.Namespace) -> int:
    from gcs.clock import WallClock
    from gcs.peers.monitor import MonitorConfig, MonitorSession, MonitorState, follow

    if args.duration is not None and not args.duration > 0:
        raise MonitorUsageError(f"--duration: expected a positive number, got {args.duration:g}")
    mission = load_mission(args.mission)
    mode, listen, connect = endpoints_for(mission.zenoh, tuple(args.connect or ()), args.mode)
    base = targets = None
    try:
        scene = load_mission_scene(mission)
        base, targets = scene.prior / scene.prior.sum(), len(scene.targets_xy_m)
    except (SceneFileError, GeneratorParamError):
        pass  # no scene here: coverage is shown as a message count only
    state = MonitorState(base=base, targets_total=targets)
    cfg = MonitorConfig(mission=mission.name, key_prefix=mission.zenoh.key_prefix, mode=mode,
                        listen=listen, connect=connect, config_file=mission.zenoh.config_file)
    clock = WallClock()
    session = MonitorSession(cfg, state, clock,
                             n_cells=None if base is None else int(base.size))
    session.open()  # a PeerBusError (one line) if it cannot
    try:
        asyncio.run(follow(session, clock, duration_s=args.duration, out=_print))
    finally:
        session.close()
    return 0


def _print(line: str) -> None:
    print(line, flush=True)
