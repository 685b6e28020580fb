"""The planner's plans are unchanged, bit for bit, by the step-latency work.

Each case flies a small seeded scene in the fast-time simulator (1 and 3 vehicles,
``lookahead`` and ``lookahead-paper``, a rough and a coarse prior) and compares
every plan's goal, mode and gain, and the mission's detections and path lengths,
with the sequences recorded before the optimisations (tests/planner/plan_sequences.py,
data in tests/planner/data/plan_sequences.npz). The endgame's rollout changed the plans on
purpose: the recorded cases fly with ``endgame_rollout = 0`` (the greedy choice they were
recorded with), and cases with the default rollout were recorded when it came. Three-vehicle
``lookahead`` cases were re-recorded when a lane a vehicle has entered came to be swept to
its end whatever the bands do (2026-12-14: one of the four changed, thrash with rollout 8).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from plan_sequences import CASES, STORE, case_key, record  # noqa: E402


@pytest.fixture(scope="module")
def stored() -> dict[str, np.ndarray]:
    with np.load(STORE) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize(("mission", "planner", "n", "budget_s", "rollout"), CASES,
                         ids=[case_key(m, p, n, r) for m, p, n, _, r in CASES])
def test_plans_are_bit_identical_to_the_recorded_ones(stored, mission, planner, n, budget_s,
                                                      rollout):
    got = record(mission, planner, n, budget_s, rollout)
    key = case_key(mission, planner, n, rollout)
    for name, arr in got.items():
        want = stored[f"{key}/{name}"]
        assert arr.shape == want.shape, name
        assert np.array_equal(arr, want), f"{key}: {name} differs"
