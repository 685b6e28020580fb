"""benchmarks.sitl_speed does not rot: its frame scanner, and one tiny real case."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mav2
from sitl_helpers import FIRST_INSTANCE, require_sitl

from benchmarks import sitl_speed


def test_frame_scanner_finds_frames_split_anywhere_and_skips_text():
    enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    att = enc.attitude_encode(123456, 0.1, 0.2, 0.3, 0, 0, 0).pack(enc)
    hb = enc.heartbeat_encode(2, 3, 0, 0, 0).pack(enc)
    data = b"AP_Logger: buffer size\n" + att + hb + att
    for cut in range(len(data)):
        sc = sitl_speed.FrameScanner()
        frames = sc.feed(data[:cut]) + sc.feed(data[cut:])
        assert [m for m, _ in frames] == [30, 0, 30]
        assert int.from_bytes(frames[0][1][:4], "little") == 123456


@pytest.mark.sitl
def test_one_tiny_case_reports_a_rate(tmp_path):
    require_sitl("px4")
    o = sitl_speed.measure(sitl_speed.Case("px4", 1, 2.0, 1), wall_s=2.0, warmup_s=0.5,
                           first_instance=FIRST_INSTANCE, base=tmp_path)
    assert o.rates[0] is not None and 0.5 < o.rates[0] < 2.5
    assert "| px4 | 1 | 2 | 1 |" in sitl_speed.row(o)
