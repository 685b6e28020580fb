"""Record the sequence of plans the paper planner makes on small seeded scenes.

Used by tests/planner/test_plan_sequence_regression.py. The stored sequences
(tests/planner/data/plan_sequences.npz) were recorded with the planner as it was
before the step-latency work (commit 1784bde); regenerate them only when a change
of the plans is intended: ``PYTHONPATH=. python tests/planner/plan_sequences.py``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from gcs.mission import load_mission, load_mission_scene
from gcs.planner.paper import LookaheadPlanner
from gcs.sim import fleet_for, simulate

DATA = Path(__file__).parent / "data"
STORE = DATA / "plan_sequences.npz"
MODES = ("lookahead", "fallback", "sweep", "hold", "wait")
#: (mission file, planner, vehicles, simulated seconds, endgame_rollout). Rollout 0 is
#: the endgame's greedy segment choice, as recorded at 1784bde; the cases with the
#: default rollout (8) were added when it came (their plans differ from then on).
CASES = [
    (mission, planner, n, budget, rollout)
    for mission, budget in (("thrash.toml", 250.0), ("coarse.toml", 180.0))
    for planner, rollout in (("lookahead", 0), ("lookahead-paper", 0), ("lookahead", 8))
    for n in (1, 3)
]


def case_key(mission: str, planner: str, n: int, rollout: int = 0) -> str:
    tail = f"_rollout{rollout}" if rollout else ""
    return f"{mission.removesuffix('.toml')}_{planner}_{n}{tail}"


def record(mission_file: str, planner: str, n: int, budget_s: float,
           rollout: int = 0) -> dict[str, np.ndarray]:
    """Fly the case in the fast-time simulator; every plan's (vehicle, t, goal, mode, gain)."""
    mission = load_mission(DATA / mission_file)
    scene = load_mission_scene(mission)
    rows: list[tuple[int, float, float, float, int, float]] = []
    original = LookaheadPlanner.step

    def step(self, now_s, state, peers, belief):
        plan = original(self, now_s, state, peers, belief)
        rows.append((self.vehicle_id, now_s, float(plan.goal_xy_m[0]),
                     float(plan.goal_xy_m[1]), MODES.index(plan.mode), float(plan.gain)))
        return plan

    LookaheadPlanner.step = step
    try:
        result = simulate(
            grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
            settings=replace(mission.search, planner=planner, endgame_rollout=rollout),
            vehicles=fleet_for(mission, scene, n), time_budget_s=budget_s,
            dt_s=mission.sim.dt_s, seed=mission.sim.seed, mission_name=mission.name,
            safety=None,  # the planner's own plans: the envelope's separation moves vehicles
        )
    finally:
        LookaheadPlanner.step = original
    a = np.array(rows, dtype=np.float64).reshape(-1, 6)
    return {
        "vehicle": a[:, 0].astype(np.int64), "t_s": a[:, 1], "goal_xy_m": a[:, 2:4],
        "mode": a[:, 4].astype(np.int64), "gain": a[:, 5],
        "path_m": np.array([v["path_length_m"] for v in result.metrics["vehicles"]]),
        "found": np.array([[d["t_s"], d["vehicle"], d["target"]]
                           for d in result.metrics["found"]], dtype=np.float64).reshape(-1, 3),
    }


def main() -> None:
    with np.load(STORE) as z:
        kept = {k: z[k] for k in z.files}
    out = {}
    for mission, planner, n, budget, rollout in CASES:
        rec = record(mission, planner, n, budget, rollout)
        key = case_key(mission, planner, n, rollout)
        for name, arr in rec.items():
            old = kept.get(f"{key}/{name}")
            if old is not None and not np.array_equal(old, arr):
                raise SystemExit(f"{key}/{name} no longer matches its recording: a plan "
                                 "change; delete the store only if it is intended")
            out[f"{key}/{name}"] = arr
        modes = {m: int((rec["mode"] == i).sum()) for i, m in enumerate(MODES)}
        print(key, len(rec["mode"]), "plans", modes, "found", len(rec["found"]))
    np.savez_compressed(STORE, **out)


if __name__ == "__main__":
    main()
