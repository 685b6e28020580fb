"""The companion link, the firmware's forwarding between links, the TCP client transport
and the standalone detector (``vehicle-sim detector``), over real sockets on 127.0.0.1."""

from __future__ import annotations

import asyncio
import re

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from vsim_helpers import (
    READY,
    Client,
    M,
    arm_and_takeoff_px4,
    detector_process,
    send_position,
    stop_process,
    stream_for,
)

from vehicle_sim.clock import ScaledClock
from vehicle_sim.detector import main as detector_main
from vehicle_sim.geo import DEFAULT_ORIGIN
from vehicle_sim.routing import ArduPilotRouter, Px4Router
from vehicle_sim.runner import SimConfig, SimThread
from vehicle_sim.scene import load_scene
from vehicle_sim.transport import ConnSpec, TcpClientLink
from vehicle_sim.vehicle import VehicleConfig

ACTIVE = M.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
SPEEDUP = 5.0
UDP = ConnSpec(mode="udpin", host="127.0.0.1", port=0)


class _Buf:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, b) -> None:
        self.frames.append(bytes(b))


def frame(msg, sysid: int = 255, compid: int = 190) -> bytes:
    out = _Buf()
    mavlink.MAVLink(out, srcSystem=sysid, srcComponent=compid).send(msg)
    return out.frames[-1]


def decoded(msg, sysid: int = 255, compid: int = 190):
    parser = mavlink.MAVLink(None)
    return parser.parse_buffer(frame(msg, sysid, compid))[0]


class _Ep:
    def __init__(self, active: bool) -> None:
        self.active = active


HB = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
GEO = mavlink.MAVLink_camera_tracking_geo_status_message(1, 1, 1, 1.0, 0.5, 0.5, 0, 0, 0, 0,
                                                         1.0, 0, 0, 0)


def test_ardupilot_router():
    """MAVLink_routing::check_and_forward / learn_route / handle_heartbeat."""
    ground, companion, spare = object(), object(), object()
    r = ArduPilotRouter(1, {ground: _Ep(True), companion: _Ep(True), spare: _Ep(False)})
    # a broadcast from the companion: nowhere yet (no route learned on the other links)
    assert r.forward_to(decoded(GEO, 1, 100), companion) == []
    # the GCS's heartbeat teaches a route on the ground link; heartbeats go to active
    # links other than theirs (the spare link has received nothing: not active)
    assert r.forward_to(decoded(HB), ground) == [companion]
    assert r.forward_to(decoded(GEO, 1, 100), companion) == [ground]  # now broadcast there
    assert r.forward_to(decoded(GEO), ground) == [companion]  # and back: the camera's route
    # for our autopilot alone: kept; for component 100 of ours: where it was seen
    cmd = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert r.forward_to(decoded(cmd), ground) == []
    to_cam = mavlink.MAVLink_command_long_message(1, 100, 2500, 0, 0, 0, 0, 0, 0, 0, 0)
    assert r.forward_to(decoded(to_cam), ground) == [companion]
    # RADIO_STATUS is never forwarded; our own frames looped back are dropped
    radio = mavlink.MAVLink_radio_status_message(0, 0, 0, 0, 0, 0, 0)
    assert r.forward_to(decoded(radio), ground) == []
    assert r.forward_to(decoded(GEO, 1, 1), ground) == []


def test_px4_router():
    """Mavlink::forward_message with component_was_seen; heartbeats forwarded too."""
    ground, companion = object(), object()
    r = Px4Router(1, {ground: _Ep(True), companion: _Ep(True)})
    assert r.forward_to(decoded(GEO, 1, 100), companion) == []  # nothing seen on ground yet
    # the camera has been seen on the companion link: broadcasts from the ground go there
    assert r.forward_to(decoded(HB), ground) == [companion]
    assert r.forward_to(decoded(GEO, 1, 100), companion) == [ground]  # the GCS seen there now
    cmd = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert r.forward_to(decoded(cmd), ground) == []  # only for us
    to_other = mavlink.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert r.forward_to(decoded(to_other), ground) == []  # system 7 never seen


@pytest.mark.integration
def test_tcp_client_link_decodes_across_reads_and_reconnects():
    payload = [frame(mavlink.MAVLink_heartbeat_message(2, 3, 0, k, 4, 3), 1, 1)
               for k in range(6)]
    stream = b"\x00junk" + b"".join(payload)

    async def main():
        got, connections = [], []

        async def serve(reader, writer):
            connections.append(writer)
            for k in range(0, len(stream), 7):  # frames split over reads
                writer.write(stream[k:k + 7])
                await writer.drain()
                await asyncio.sleep(0.001)
            writer.close()  # dropped: the client comes back

        server = await asyncio.start_server(serve, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        stop = asyncio.Event()
        clock = ScaledClock(1.0)
        link = TcpClientLink(ConnSpec(mode="tcp", host="127.0.0.1", port=port), clock.now,
                             lambda m, t: got.append(m), retry_s=0.05)
        task = asyncio.ensure_future(link.run(stop))
        for _ in range(200):
            await asyncio.sleep(0.01)
            if len(connections) >= 2 and len(got) >= 12:
                break
        stop.set()
        await task
        server.close()
        return got, link

    got, link = asyncio.run(main())
    assert [m.custom_mode for m in got[:6]] == list(range(6))
    assert len(got) >= 12 and link.connects >= 2 and link.malformed >= 1


@pytest.mark.parametrize("argv, flag", [
    ([], "--scene"),
    (["--scene", "/nonexistent.npz", "--connect", "tcp:127.0.0.1:5762"], "--scene"),
    (["--connect", "serial:/dev/ttyS0"], "--connect"),
    (["--connect", "tcp:127.0.0.1:0"], "--connect"),
    (["--sysid", "0"], "--sysid"),
    (["--component", "300"], "--component"),
    (["--fov", "0"], "--fov"),
    (["--p-detect", "1.5"], "--p-detect"),
    (["--rate", "0"], "--rate"),
    (["--home", "1,2"], "--home"),
])
def test_detector_bad_flags_are_one_line_exit_2(tmp_path, capsys, argv, flag):
    p = tmp_path / "s.npz"
    np.savez(p, prior=np.ones((4, 4)), cell_size=np.float64(1.0), targets=np.zeros((0, 2)))
    base = {"--scene": str(p), "--connect": "udpin:127.0.0.1:0"}
    full = list(argv)
    for name, value in base.items():
        if name not in full and name != flag:
            full += [name, value]
    assert detector_main(full) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"vehicle-sim detector: error: {flag}: ")


def scene_file(tmp_path):
    """Targets 0-2 along the flight line y = 10 (from x = 10 to 25), 3 off it."""
    p = tmp_path / "s.npz"
    np.savez(p, prior=np.ones((20, 30)), cell_size=np.float64(1.0),
             targets=np.array([[10.3, 10.2], [15.0, 11.0], [22.0, 9.5], [15.0, 16.0]]),
             starts=np.array([[10.0, 10.0]]))
    return p


def companion_sim(profile: str, scene_path, camera: bool) -> SimThread:
    vehicles = [VehicleConfig(sysid=1, profile=profile, start_xy_m=(10.0, 10.0), camera=camera,
                              params=dict(READY))]
    cfg = SimConfig(vehicles=vehicles, conns=[UDP], companions=[UDP],
                    scene=load_scene(scene_path))
    return SimThread(cfg, ScaledClock(SPEEDUP))


def take_off(c: Client, profile: str) -> None:
    if profile == "px4":
        arm_and_takeoff_px4(c)
        return
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == 0
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 2.5).result == 0
    stream_for(c, 3.0 / SPEEDUP, 10, lambda: None)


@pytest.mark.integration
@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_a_detection_from_the_companion_link_reaches_the_ground_link(tmp_path, profile):
    """The detector (sysid 1, component 100) on the companion link asks for
    GLOBAL_POSITION_INT on its own link, and its broadcast CAMERA_TRACKING_GEO_STATUS is
    forwarded to the ground link; the ground link's own rates stay as they were."""
    path = scene_file(tmp_path)
    sim = companion_sim(profile, path, camera=False)
    comp_port = sim.companion_ports()[0]
    det = detector_process("--scene", str(path), "--connect", f"udpout:127.0.0.1:{comp_port}",
                           "--sysid", "1", "--speedup", str(SPEEDUP))
    c = Client(sim.ports()[0])
    try:
        assert det.stdout.readline().startswith("vehicle-sim detector: component 100 of "
                                                "system 1 on udpout:")
        c.heartbeat_of(1)
        take_off(c, profile)
        geo = c.recv("CAMERA_TRACKING_GEO_STATUS", 5.0, cond=lambda m: m.tracking_status == ACTIVE)
        assert (geo.get_srcSystem(), geo.get_srcComponent()) == (1, 100)
        lat, lon, _ = DEFAULT_ORIGIN.enu_to_wgs84(10.3, 10.2, 0.0)
        assert (geo.lat, geo.lon) == (round(lat * 1e7), round(lon * 1e7))
        companion_ep = sim.running.companion_endpoints[0]
        assert companion_ep.intervals_s[M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT] == \
            pytest.approx(0.1)
        ground_ep = sim.running.endpoints[0]
        msgs = c.collect(1.0 / SPEEDUP * 2)
        n_gpi = sum(m.get_type() == "GLOBAL_POSITION_INT" for m in msgs)
        if profile == "ardupilot":
            assert n_gpi == 0  # never asked for on the ground link
            assert ground_ep.intervals_s[M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT] == 0
        else:
            assert n_gpi <= 12  # normal mode's 5 Hz, not the companion's 10 Hz
        assert sim.running.routers[0].forwarded > 0
    finally:
        code, out, err = stop_process(det)
        c.close()
        sim.stop()
    assert code == 0, err
    assert re.search(r"stopped; 1 detections reported \(targets 0\), \d+ position messages "
                     r"received, \d+ reports sent", out), out


@pytest.mark.integration
def test_the_detector_reports_what_the_built_in_camera_reports(tmp_path):
    """The same trajectory, the same reporting class: the built-in camera (component 100)
    and the detector (component 101, on the companion link) detect the same targets in
    the same order."""
    path = scene_file(tmp_path)
    sim = companion_sim("px4", path, camera=True)
    comp_port = sim.companion_ports()[0]
    det = detector_process("--scene", str(path), "--connect", f"udpout:127.0.0.1:{comp_port}",
                           "--component", "101", "--speedup", str(SPEEDUP))
    c = Client(sim.ports()[0])
    try:
        det.stdout.readline()
        take_off(c, "px4")
        send_position(c, 0.0, 0.0, -2.5)
        assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6).result == 0
        stream_for(c, 6.0 / SPEEDUP, 10, lambda: send_position(c, 0.0, 15.0, -2.5))
        stream_for(c, 1.0 / SPEEDUP, 10, lambda: send_position(c, 0.0, 15.0, -2.5))
        reports = c.box.get("CAMERA_TRACKING_GEO_STATUS", [])
        assert {m.get_srcComponent() for m in reports if m.tracking_status == ACTIVE} == \
            {100, 101}
        built_in = sim.running.cameras[0].reporter.reported
    finally:
        code, out, _ = stop_process(det)
        c.close()
        sim.stop()
    assert built_in == [0, 1, 2]
    assert code == 0 and "3 detections reported (targets 0, 1, 2)" in out
