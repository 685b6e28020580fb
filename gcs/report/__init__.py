"""The operator's report in ``--out``: report.json, report.md, map.png, GeoJSON, tlogs."""

from gcs.report.build import build_report, write_report

__all__ = ["build_report", "write_report"]
