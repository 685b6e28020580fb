"""The mission journal's format (gcs.journal): framing, torn and corrupt records, fsync,
exact arrays; and the mission clock continued from its origin (gcs.clock)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from gcs.clock import ScaledClock, unix_time_s
from gcs.journal import (
    JournalError,
    JournalWriter,
    decode_array,
    encode_array,
    frame,
    read_journal,
    unframe,
)

ROOT = Path(__file__).resolve().parents[1]


def write_records(path: Path, records: list[dict]) -> None:
    w = JournalWriter(path)
    for r in records:
        w.append(r, sync=r["kind"] == "detection")
    w.close()


RECORDS = [{"kind": "start", "v": 1, "name": "ünïcode\nnewline"},
           {"kind": "detection", "vehicle": 1, "target": 3, "t_s": 12.5},
           {"kind": "state", "vehicle": 2, "pos_ned_m": [1.0, -2.0, -2.6], "battery": None},
           {"kind": "end"}]


def test_records_round_trip_one_checked_line_each(tmp_path):
    path = tmp_path / "journal.jsonl"
    write_records(path, RECORDS)
    read = read_journal(path)
    assert read.records == RECORDS and read.warnings == []
    assert read.good_bytes == path.stat().st_size
    lines = path.read_bytes().split(b"\n")
    assert len(lines) == len(RECORDS) + 1 and lines[-1] == b""
    assert all(unframe(line) == r for line, r in zip(lines, RECORDS, strict=False))


def test_appending_continues_the_same_journal(tmp_path):
    path = tmp_path / "journal.jsonl"
    write_records(path, RECORDS[:2])
    write_records(path, RECORDS[2:])
    assert read_journal(path).records == RECORDS


@pytest.mark.parametrize("cut", [1, 9, 20, -2])
def test_a_torn_last_record_is_skipped_with_a_warning(tmp_path, cut):
    path = tmp_path / "journal.jsonl"
    write_records(path, RECORDS)
    data = path.read_bytes()
    last = len(frame(RECORDS[-1]))
    keep = len(data) - last + (cut if cut > 0 else last + cut)
    path.write_bytes(data[:keep])  # a crash in the middle of writing the last record
    read = read_journal(path)
    assert read.records == RECORDS[:-1]
    assert read.good_bytes == len(data) - last
    (warning,) = read.warnings
    assert str(path) in warning and f"record {len(RECORDS)} is torn" in warning


def test_a_complete_last_line_that_fails_its_check_is_torn_too(tmp_path):
    path = tmp_path / "journal.jsonl"
    write_records(path, RECORDS)
    data = bytearray(path.read_bytes())
    data[-5] ^= 0x20  # the last record's body, its newline intact
    path.write_bytes(bytes(data))
    read = read_journal(path)
    assert read.records == RECORDS[:-1] and len(read.warnings) == 1


def test_a_corrupt_record_in_the_middle_is_an_error_naming_file_and_record(tmp_path):
    path = tmp_path / "journal.jsonl"
    write_records(path, RECORDS)
    data = bytearray(path.read_bytes())
    second = data.index(b"\n") + 1 + 12
    data[second] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(JournalError) as e:
        read_journal(path)
    assert str(path) in str(e.value) and "record 2 is corrupt" in str(e.value)


def test_a_missing_journal_is_an_error():
    with pytest.raises(JournalError, match="no journal here"):
        read_journal(Path("/nonexistent/journal.jsonl"))


def test_a_resumed_writer_cuts_the_torn_tail_before_appending(tmp_path):
    path = tmp_path / "journal.jsonl"
    write_records(path, RECORDS[:3])
    with path.open("ab") as f:
        f.write(b"0badf00d {\"kind\":\"sta")  # torn
    read = read_journal(path)
    assert len(read.warnings) == 1
    w = JournalWriter(path, truncate_to=read.good_bytes)
    w.append(RECORDS[3], sync=True)
    w.close()
    assert read_journal(path).records == RECORDS  # and no corrupt record in the middle


def test_detections_are_fsynced_at_once_states_in_batches(tmp_path, monkeypatch):
    calls = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    w = JournalWriter(tmp_path / "journal.jsonl")
    calls.clear()  # creating the file synced its folder
    w.append({"kind": "state"})
    w.append({"kind": "state"})
    assert calls == []
    w.append({"kind": "detection", "target": 1}, sync=True)
    assert len(calls) == 1  # durable before append returns
    w.sync()
    assert len(calls) == 1  # nothing new since
    w.append({"kind": "state"})
    w.sync()
    assert len(calls) == 2
    w.close()


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.int64, np.bool_])
def test_arrays_encode_exactly(dtype):
    rng = np.random.default_rng(1)
    a = (rng.random((7, 13)) > 0.5) if dtype is np.bool_ else (rng.random((7, 13)) * 1e3
                                                                ).astype(dtype)
    b = decode_array(encode_array(a))
    assert b.dtype == a.dtype and b.shape == a.shape and np.array_equal(a, b)


def test_a_scaled_clock_with_an_origin_continues_mission_time():
    first = ScaledClock(10.0)
    origin = first.origin_unix_s
    again = ScaledClock(10.0, origin_unix_s=origin)
    assert abs(again.now() - first.now()) < 0.05
    late = ScaledClock(10.0, origin_unix_s=unix_time_s() - 3.0)  # started 3 s of wall ago
    assert 29.9 < late.now() < 31.0
