"""Run many ``gcs`` / ``vehicle-sim`` command lines in one interpreter (for
tests/test_bad_input_cli.py), so that a table of bad inputs costs one Python start-up.

``python tests/cli_batch.py OUT.json < CALLS.json``: CALLS is a JSON list of
``[prog, argv]``, prog ``"gcs"`` or ``"vehicle-sim"``; OUT gets a JSON list of
``{"rc": ..., "stdout": ..., "stderr": ...}``, one per call. Each call gets fresh
stdout/stderr buffers; an exception escaping ``main`` is printed there as the
interpreter would (a traceback) and its rc is ``"raised"``. Nothing here decides
whether a case passed: the test does.

A case the product wrongly accepts must not fly: ``gcs run``'s MissionRunner and
vehicle-sim's server are replaced by stubs that raise (so the case shows a traceback
and fails) instead of starting vehicles or serving forever. ``gcs simulate`` of a
wrongly accepted mission just runs (the tests' missions are tiny).
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import traceback


class AcceptedBadInput(Exception):
    """The command went past its input checks."""


def _refuse_to_fly(*args: object, **kwargs: object) -> None:
    raise AcceptedBadInput("the input was accepted: the command would have started flying")


def _stub_flying() -> None:
    import gcs.run
    import vehicle_sim.cli

    gcs.run.MissionRunner = _refuse_to_fly  # type: ignore[assignment,misc]
    vehicle_sim.cli._serve = _refuse_to_fly  # type: ignore[assignment]


def run_one(prog: str, argv: list[str]) -> dict[str, object]:
    import gcs.cli
    import vehicle_sim.cli

    main = {"gcs": gcs.cli.main, "vehicle-sim": vehicle_sim.cli.main}[prog]
    out, err = io.StringIO(), io.StringIO()
    rc: object
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as e:  # argparse
            rc = e.code
        except BaseException:  # noqa: BLE001 - reported to the test as a traceback
            traceback.print_exc()
            rc = "raised"
    return {"rc": rc, "stdout": out.getvalue(), "stderr": err.getvalue()}


def main() -> None:
    calls = json.load(sys.stdin)
    _stub_flying()
    results = [run_one(prog, argv) for prog, argv in calls]
    with open(sys.argv[1], "w", encoding="utf-8") as f:
        json.dump(results, f)


if __name__ == "__main__":
    main()
